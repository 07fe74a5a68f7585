"""Rooms expose their interface from their `__init__` without importing it all at once.

A room's `__init__` names what the other rooms use and where it lives; a name is
imported the first time it is asked for (PEP 562), so `from campaign.planning
import draw_plan` loads matplotlib only in the command that draws.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, exports: dict[str, str]) -> Callable[[str], Any]:
    """A module `__getattr__` that imports `exports[name]` (a submodule) on first use.

    A name may not be a submodule's too: importing the submodule binds its name on
    the package, which would then shadow the export.
    """
    clash = set(exports) & set(exports.values())
    if clash:
        raise ValueError(f"{package}: exports named like its submodules: {sorted(clash)}")

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    return __getattr__
