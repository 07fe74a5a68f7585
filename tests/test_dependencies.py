"""Every package the code imports is declared in pyproject.toml with a floor, and the floors
the minimum-versions CI job installs are exactly those (.ci/minimum_versions.py)."""

import ast
import importlib.util
import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ["cts_core", "schemas", "drivers", "campaign"]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def minimum_versions():
    spec = importlib.util.spec_from_file_location(
        "minimum_versions", ROOT / ".ci/minimum_versions.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def declared(*groups: str) -> set[str]:
    requirements = list(PROJECT["dependencies"])
    for group in groups:
        requirements += PROJECT["optional-dependencies"][group]
    return {normal(re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", r).group()) for r in requirements}


def runtime_imports(path: Path) -> set[str]:
    """Top-level names of what a file imports, leaving out `if TYPE_CHECKING:` blocks
    (those are the type checker's, not the program's) and relative imports."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text()))
    return found


def distributions_imported(folders: list[str]) -> dict[frozenset[str], str]:
    """The distributions that provide each third-party module the files under `folders`
    import (one module may come from several: typer and typer-slim) -> a file that does."""
    local = set(PRODUCT)
    for folder in ("tests", "bench", "examples"):
        local |= {p.stem for p in (ROOT / folder).glob("*.py")}
    owners = packages_distributions()
    found: dict[frozenset[str], str] = {}
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for name in runtime_imports(path) - local - set(sys.stdlib_module_names):
                assert name in owners, f"{path.relative_to(ROOT)} imports {name}: not installed"
                providers = frozenset(normal(d) for d in owners[name])
                found.setdefault(providers, str(path.relative_to(ROOT)))
    return found


def undeclared(imported: dict[frozenset[str], str], allowed: set[str]) -> dict[str, str]:
    return {"/".join(sorted(d)): where for d, where in imported.items() if not d & allowed}


def test_the_product_declares_every_package_it_imports_and_no_other():
    imported = distributions_imported(PRODUCT)
    missing = undeclared(imported, declared())
    assert not missing, f"imported but not in [project] dependencies: {missing}"
    assert declared() - set().union(*imported) == set(), "declared but imported by nothing"


def test_the_suite_and_the_benchmarks_import_only_what_is_declared():
    imported = distributions_imported(["tests", "bench", "examples"])
    missing = undeclared(imported, declared("suite"))
    assert not missing, f"imported but not declared (dependencies or the suite extra): {missing}"


def test_the_minimum_versions_job_pins_every_floor_that_is_declared():
    floors = minimum_versions().floors()
    assert set(floors) == declared("suite")
    assert floors["mcap"] == "1.5"  # LogWriter calls Writer.flush(), which came in 1.5
    for requirement in [*PROJECT["dependencies"], *PROJECT["optional-dependencies"]["suite"]]:
        name, floor = re.match(r"([A-Za-z0-9._-]+)\s*>=\s*([0-9][^,;\s]*)", requirement).groups()
        assert floors[normal(name)] == floor


def test_a_dependency_without_a_floor_is_refused(tmp_path):
    pyproject = tmp_path / "pyproject.toml"
    pyproject.write_text(
        '[project]\ndependencies = ["numpy>=1.26", "pandas"]\n'
        '[project.optional-dependencies]\nsuite = ["pytest>=8"]\n'
    )
    with pytest.raises(ValueError, match="'pandas' declares no floor"):
        minimum_versions().floors(pyproject)
    pyproject.write_text(
        '[project]\ndependencies = ["numpy>=1.26,<3", "foo[bar] >= 2.0"]\n'
        '[project.optional-dependencies]\nsuite = ["pytest>=8"]\n'
    )
    assert minimum_versions().floors(pyproject) == {"numpy": "1.26", "foo": "2.0", "pytest": "8"}


def test_the_ci_runs_the_readmes_command_first_then_the_minimum_versions():
    readme = (ROOT / "README.md").read_text()
    command = re.search(r"Run the tests.*?\n\n    (.+?)\n", readme, re.S).group(1)
    steps = [
        line
        for line in (ROOT / ".ci/run").read_text().splitlines()
        if line and not line.startswith(("#", "set ", "cd "))
    ]
    assert steps[0] == command
    assert any("minimum_versions.py" in line for line in steps[1:])
