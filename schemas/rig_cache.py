"""Rig files already validated, kept as the rig they gave, for the commands a person types most.

`cts ik`, `cts fk`, `cts status`, `cts home`, `cts jog`, `cts park` and
`cts firmware-sim` open a rig and do little else (docs/rig-file.md); validating the
rig file (its YAML and the pydantic models of `schemas.rig`) costs them more than all
the rest of their work. So the first time a rig file is opened this way it is
validated as every rig file is (`schemas.rig`, the format's one definition), and the
`cts_core.rig.Rig` it gave is kept as JSON in the user's cache folder
(`$XDG_CACHE_HOME/cts/rigs`, else `~/.cache/cts/rigs`), named by the SHA-256 of the
file's text and of the source of the code that turns a text into a rig. The next time
the same text is opened by the same code, the rig is rebuilt from that JSON through
the same constructors (`cts_core`'s own checks run again), without YAML or pydantic.

A file with any problem is never kept (it is validated each time, and its problems
reported as usual); a cache folder that cannot be read or written is passed over.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import os
import re
from pathlib import Path
from typing import Any

from cts_core.rig import Rig

from .files import MAX_YAML_BYTES, FileRefused, read_bounded_text

BUILTIN_DIR = Path(__file__).parent / "rigs"
NAME = re.compile(r"^[A-Za-z0-9._-]+$")

# The code between a rig file's text and its Rig: a change to any of it is a new key.
_SCHEMAS = Path(__file__).parent
_CORE = _SCHEMAS.parent / "cts_core"
# A Rig is made of cts_core's frozen dataclasses only: the JSON may name no other class.
_CORE_PACKAGE = "cts_core"


def builtin_rigs() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def resolve_rig_path(name_or_path: str, base_dir: Path | None = None) -> Path:
    """A built-in name (`ttp`) or a path, relative to `base_dir` when given."""
    if NAME.match(name_or_path) and not name_or_path.endswith((".yaml", ".yml")):
        builtin = BUILTIN_DIR / f"{name_or_path}.yaml"
        if builtin.exists():
            return builtin
    path = Path(name_or_path)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return path


def load_rig_cached(name_or_path: str) -> Rig:
    """The rig named by `--rig NAME|PATH`, as `schemas.rig.load_rig` gives it.

    Raises SourceError (FILE:LINE:COLUMN problems) for anything wrong, as it does.
    """
    path = resolve_rig_path(name_or_path)
    try:
        text = read_bounded_text(path, MAX_YAML_BYTES)
    except (OSError, UnicodeDecodeError, FileRefused):
        text = None  # schemas.rig reads it again and says what is wrong
    kept = None if text is None else _kept(text)
    if kept is not None:
        rig = _read(kept)
        if rig is not None:
            return rig
    from .rig import load_rig

    rig = load_rig(name_or_path)
    if kept is not None:
        _write(kept, rig)
    return rig


def cache_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cts" / "rigs"


def _kept(text: str) -> Path | None:
    digest = hashlib.sha256(text.encode())
    try:
        for source in sorted((*_SCHEMAS.glob("*.py"), *_CORE.glob("*.py"))):
            digest.update(source.read_bytes())
    except OSError:
        return None  # installed without its sources: nothing to key the cache on
    return cache_folder() / f"{digest.hexdigest()}.json"


def _read(kept: Path) -> Rig | None:
    try:
        rig = _decode(json.loads(kept.read_text()))
    except (OSError, ValueError, TypeError, KeyError):
        return None  # absent, or not what this code wrote: validate again
    return rig if isinstance(rig, Rig) else None


def _write(kept: Path, rig: Rig) -> None:
    try:
        kept.parent.mkdir(parents=True, exist_ok=True)
        partial = kept.with_name(f"{kept.name}.{os.getpid()}.partial")
        partial.write_text(json.dumps(_encode(rig)))
        os.replace(partial, kept)  # whole or not at all, whoever else writes it
    except OSError:
        pass  # a cache only: the next start validates again


def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
        cls = type(value)
        return {"class": f"{cls.__module__}:{cls.__qualname__}", "fields": fields}
    if isinstance(value, tuple):
        return {"tuple": [_encode(item) for item in value]}
    if value is None or isinstance(value, str | int | float):
        return value
    raise TypeError(f"rig cache: cannot keep a {type(value).__name__}")


def _decode(tree: Any) -> Any:
    if isinstance(tree, dict):
        if "tuple" in tree:
            return tuple(_decode(item) for item in tree["tuple"])
        cls = _core_dataclass(tree["class"])
        return cls(**{name: _decode(value) for name, value in tree["fields"].items()})
    if tree is None or isinstance(tree, str | int | float):
        return tree
    raise TypeError(f"rig cache: unexpected {type(tree).__name__}")


def _core_dataclass(name: str) -> type[Any]:
    """`cts_core.MODULE:CLASS`, a dataclass of cts_core; KeyError for anything else."""
    module, _, qualname = name.partition(":")
    if module.split(".")[0] != _CORE_PACKAGE or not qualname.isidentifier():
        raise KeyError(name)
    cls = getattr(importlib.import_module(module), qualname, None)
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise KeyError(name)
    return cls
