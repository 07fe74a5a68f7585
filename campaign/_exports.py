"""Rooms expose their interface from their `__init__` without importing it all at once.

A room's face is one list: the imports under `if TYPE_CHECKING:` in its `__init__`,
one name a line, `from campaign.ROOM.MODULE import NAME as NAME` (the `as NAME` is the
explicit re-export that `mypy --strict` asks for). The type checker reads them as they
are; at run time they do not run, and `lazy_exports` reads the same lines from the
file to import each name the first time it is asked for (PEP 562), so `from
campaign.planning import draw_plan` loads matplotlib only in the command that draws.
Adding a name to a room's face is adding its line there; nothing else.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def face(package: str, init_file: str) -> dict[str, tuple[str, str]]:
    """Each exported name -> (module, name there): the `from M import N as N` of `init_file`.

    Those at its top level (a room whose face is imported at once) and those under `if
    TYPE_CHECKING:` (a lazy face). Raises ValueError for a lazy face the runtime could not
    honour: a statement there that is not `from MODULE import NAME as NAME`, or a name
    that is also a submodule's (importing the submodule binds its name on the package,
    which would then shadow the export).
    """
    tree = ast.parse(Path(init_file).read_text(), init_file)
    names: dict[str, tuple[str, str]] = {}
    lazy: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for statement in node.body:
                if not _is_reexport(statement):
                    raise ValueError(
                        f"{init_file}:{statement.lineno}: a room's face is "
                        "`from MODULE import NAME as NAME`, one name a line"
                    )
                lazy |= _add(names, package, statement)
        elif _is_reexport(node):
            _add(names, package, node)
    modules = {module.rsplit(".", 1)[-1] for module, _ in names.values()}
    clash = lazy & modules
    if clash:
        raise ValueError(f"{package}: exports named like its submodules: {sorted(clash)}")
    return names


def lazy_exports(
    package: str, init_file: str
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A module `__getattr__` and `__dir__` that serve the package's face (see `face`).

    The face is read on the first look-up, not at import, and each name is kept on the
    package once imported.
    """
    table: dict[str, tuple[str, str]] = {}

    def exports() -> dict[str, tuple[str, str]]:
        if not table:
            table.update(face(package, init_file))
        return table

    def __getattr__(name: str) -> Any:
        where = exports().get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where[0]), where[1])
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports()) | set(vars(sys.modules[package])))

    return __getattr__, __dir__


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _is_reexport(statement: ast.stmt) -> bool:
    """`from MODULE import NAME as NAME`: the form mypy --strict takes for a re-export."""
    return (
        isinstance(statement, ast.ImportFrom)
        and statement.module is not None
        and all(alias.asname == alias.name for alias in statement.names)
    )


def _add(names: dict[str, tuple[str, str]], package: str, statement: ast.stmt) -> set[str]:
    assert isinstance(statement, ast.ImportFrom) and statement.module is not None
    module = statement.module
    if statement.level:
        base = package.rsplit(".", statement.level - 1)[0] if statement.level > 1 else package
        module = f"{base}.{module}"
    added = {alias.name for alias in statement.names}
    for name in added:
        names[name] = (module, name)
    return added
