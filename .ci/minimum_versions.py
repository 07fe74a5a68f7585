"""The dependencies of pyproject.toml pinned at their declared floors, as a pip constraints file.

Run: python .ci/minimum_versions.py > min.txt && pip install -c min.txt -e ".[suite]"

pyproject.toml is the one list: this derives the pins from its `>=` floors (the project's
dependencies and its `suite` extra, what `python -m pytest` needs), so the CI job that
runs the suite on them (`.ci/run`) tests exactly the floors that are declared. A
dependency without a floor is an error here (tests/test_dependencies.py runs this too).
The `check` extra (ruff, mypy, stubs) is not pinned: it does not run in that job.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"
# name, optional extras, then the floor: `numpy>=1.26`, `foo[bar]>=2`, `baz>=1.0,<3`.
_FLOOR = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[[^\]]*\])?\s*>=\s*([0-9][^,;\s]*)")


SUITE_EXTRA = "suite"


def requirements(pyproject: Path = PYPROJECT) -> list[str]:
    """The requirement strings the suite runs on: the dependencies, then the suite extra's."""
    project = tomllib.loads(pyproject.read_text())["project"]
    return [*project["dependencies"], *project["optional-dependencies"][SUITE_EXTRA]]


def floors(pyproject: Path = PYPROJECT) -> dict[str, str]:
    """Each dependency's name and its declared floor; ValueError naming any without one."""
    pins: dict[str, str] = {}
    for requirement in requirements(pyproject):
        match = _FLOOR.match(requirement)
        if match is None:
            raise ValueError(f"{pyproject.name}: {requirement!r} declares no floor (NAME>=VERSION)")
        pins[re.sub(r"[-_.]+", "-", match.group(1)).lower()] = match.group(2)  # PEP 503
    return pins


def main() -> None:
    try:
        pins = floors()
    except ValueError as exc:
        sys.exit(f"minimum_versions: {exc}")
    for name, version in sorted(pins.items()):
        print(f"{name}=={version}")


if __name__ == "__main__":
    main()
