"""The layers and the rooms import in one direction only, and importing the CLI is light."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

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


@pytest.mark.parametrize(
    "room", ["planning", "runner", "log", "analysis", "calibration", "daq", "steps"]
)
def test_every_name_a_room_exposes_resolves_to_what_it_names(room):
    import importlib
    import types

    package = importlib.import_module(f"campaign.{room}")
    names = getattr(package, "EXPORTS", None) or package.__all__
    assert names
    for name in names:
        value = getattr(package, name)
        assert not isinstance(value, types.ModuleType), f"campaign.{room}.{name} is a module"
