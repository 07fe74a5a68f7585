"""The layers and the rooms import in one direction only, and importing the CLI is light."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from campaign._exports import face

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ["cts_core", "schemas", "drivers", "campaign"]  # each may import only those before it
ROOMS = {  # within campaign: the rooms each room may import
    "planning": set(),
    "log": set(),
    "daq": set(),
    "steps": {"planning", "log", "daq"},
    "runner": {"planning", "log", "daq", "steps"},
    "analysis": {"planning", "log", "steps"},
    "calibration": {"planning", "log"},
    "cli": {"planning", "log", "runner", "analysis", "calibration", "daq", "steps"},
}


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


@pytest.mark.parametrize("layer", LAYERS)
def test_no_import_runs_upward(layer):
    above = LAYERS[LAYERS.index(layer) + 1 :]
    for path in (ROOT / layer).rglob("*.py"):
        for name in imports(path):
            assert name.split(".")[0] not in above, f"{path.relative_to(ROOT)} imports {name}"


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_rooms_import_in_one_direction(room):
    allowed = ROOMS[room] | {room}
    for path in (ROOT / "campaign" / room).rglob("*.py"):
        for name in imports(path):
            parts = name.split(".")
            if parts[0] == "campaign" and len(parts) > 1 and parts[1] in ROOMS:
                assert parts[1] in allowed, f"{path.relative_to(ROOT)} imports {name}"


def test_the_cli_loads_nothing_heavy_at_import():
    code = (
        "import sys; import campaign.cli.app; "
        "heavy = [m for m in ('pandas', 'pyarrow', 'matplotlib', 'can', 'cantools', 'serial', "
        "'mcap', 'numpy', 'pydantic') if m in sys.modules]; print(' '.join(heavy))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == ""


FACED = sorted(set(ROOMS) - {"cli"})  # the rooms the others enter by their faces


def room_face(room: str) -> dict[str, tuple[str, str]]:
    return face(f"campaign.{room}", str(ROOT / "campaign" / room / "__init__.py"))


def product_modules():
    for layer in LAYERS:
        yield from (ROOT / layer).rglob("*.py")


def import_froms(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node


@pytest.mark.parametrize("room", FACED)
def test_every_name_a_room_exposes_resolves_to_what_it_names(room):
    import importlib
    import types

    package = importlib.import_module(f"campaign.{room}")
    names = room_face(room)
    assert names
    assert set(names) <= set(dir(package))
    for name, (module, original) in names.items():
        value = getattr(package, name)
        assert not isinstance(value, types.ModuleType), f"campaign.{room}.{name} is a module"
        assert value is getattr(importlib.import_module(module), original)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        package.no_such_name  # noqa: B018


def test_another_rooms_modules_are_entered_by_its_face_only():
    """`from campaign.log import LogWriter`, never `from campaign.log.writer import ...`
    from outside the log room, and only names its face lists."""
    faces = {room: set(room_face(room)) for room in FACED}
    for path in (ROOT / "campaign").rglob("*.py"):
        here = path.relative_to(ROOT / "campaign").parts
        own = here[0] if len(here) > 1 else None
        for name in imports(path):
            parts = name.split(".")
            if parts[0] == "campaign" and len(parts) > 2 and parts[1] in ROOMS:
                assert parts[1] == own, f"{path.relative_to(ROOT)} reaches past a face: {name}"
        for node in import_froms(path):
            parts = node.module.split(".")
            if len(parts) == 2 and parts[0] == "campaign" and parts[1] in faces and parts[1] != own:
                for alias in node.names:
                    assert alias.name in faces[parts[1]], (
                        f"{path.relative_to(ROOT)}:{node.lineno}: campaign.{parts[1]} has no "
                        f"{alias.name} on its face"
                    )


def test_no_module_imports_another_modules_private_names():
    for path in product_modules():
        for node in import_froms(path):
            if node.module == "__future__":
                continue
            for alias in node.names:
                private = alias.name.startswith("_") and not alias.name.startswith("__")
                assert not private, (
                    f"{path.relative_to(ROOT)}:{node.lineno} imports {node.module}.{alias.name}"
                )


def test_a_lazy_face_refuses_what_it_could_not_serve(tmp_path):
    init = tmp_path / "__init__.py"
    init.write_text("if TYPE_CHECKING:\n    from pkg.mod import a\n")
    with pytest.raises(ValueError, match="NAME as NAME"):
        face("pkg", str(init))
    init.write_text("if TYPE_CHECKING:\n    from pkg.mod import mod as mod\n")
    with pytest.raises(ValueError, match="named like its submodules"):
        face("pkg", str(init))
    init.write_text(
        "if TYPE_CHECKING:\n    from .mod import a as a\n    from pkg.other import b as b\n"
    )
    assert face("pkg", str(init)) == {"a": ("pkg.mod", "a"), "b": ("pkg.other", "b")}
