"""numpy, imported the first time a function needs it.

The modules a single pose goes through (kinematics, limits, steps, shapes, scene) take
scalars through `math` and arrays through numpy. They import `np` from here, so that
`cts ik` and `cts fk`, which solve one pose, never pay numpy's import (about a tenth of
a second of CPU, more than the rest of the command). The type checker sees numpy itself:

    if TYPE_CHECKING:
        import numpy as np
    else:
        from .lazy_numpy import np
"""

from __future__ import annotations

import importlib
from typing import Any


class LazyModule:
    """A module imported on its first attribute look-up; each attribute kept once read."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attribute: str) -> Any:
        value = getattr(importlib.import_module(self._name), attribute)
        setattr(self, attribute, value)  # the next look-up is a plain attribute
        return value

    def __repr__(self) -> str:
        return f"<{self._name}, imported on first use>"


np = LazyModule("numpy")
