"""The validated rigs the small commands keep (schemas/rig_cache.py): the same rig as the
rig file gives, never a file with a problem, never a stale one."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from schemas.problems import SourceError
from schemas.rig import BUILTIN_DIR, load_rig
from schemas.rig_cache import cache_folder, load_rig_cached

TTP = (BUILTIN_DIR / "ttp.yaml").read_text()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "cts" / "rigs"


def kept(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.json")) if cache.exists() else []


def test_a_rig_is_kept_once_and_rebuilt_equal_to_the_validated_one(cache):
    assert cache_folder() == cache
    first = load_rig_cached("ttp")
    assert first == load_rig("ttp")
    assert len(kept(cache)) == 1
    second = load_rig_cached("ttp")
    assert second == first and second is not first
    assert second.collision is not None and second.collision.parent  # every part came back
    assert len(kept(cache)) == 1


def test_a_polygon_and_a_changed_text_give_a_new_key_and_the_new_rig(tmp_path, cache):
    path = tmp_path / "rig.yaml"
    path.write_text(TTP)
    assert load_rig_cached(str(path)).axes.dx.steps_per_mm == 200
    changed = TTP.replace("steps_per_mm: 200", "steps_per_mm: 400", 1)
    assert changed != TTP
    path.write_text(changed)
    rig = load_rig_cached(str(path))
    assert rig == load_rig(str(path)) and rig.axes.dx.steps_per_mm == 400
    assert len(kept(cache)) == 2


def test_a_file_with_a_problem_is_never_kept(tmp_path, cache):
    path = tmp_path / "rig.yaml"
    path.write_text(TTP.replace("steps_per_mm: 200", "steps_per_mm: -1", 1))
    with pytest.raises(SourceError) as cached:
        load_rig_cached(str(path))
    with pytest.raises(SourceError) as direct:
        load_rig(str(path))
    assert str(cached.value) == str(direct.value) and "steps_per_mm" in str(cached.value)
    with pytest.raises(SourceError, match="no such rig file"):
        load_rig_cached(str(tmp_path / "missing.yaml"))
    assert kept(cache) == []


@pytest.mark.parametrize(
    "damage",
    [
        "{not json",
        '{"class": "os:system", "fields": {}}',
        '{"class": "cts_core.errors:LimitError", "fields": {}}',
        '{"class": "cts_core.limits:Range"}',
    ],
)
def test_a_damaged_or_foreign_entry_is_validated_again_and_replaced(cache, damage):
    load_rig_cached("ttp")
    (entry,) = kept(cache)
    entry.write_text(damage)
    assert load_rig_cached("ttp") == load_rig("ttp")
    assert json.loads(entry.read_text())["class"] == "cts_core.rig:Rig"


def test_an_entry_that_breaks_a_rule_of_the_rig_is_refused_by_its_constructor(cache):
    load_rig_cached("ttp")
    (entry,) = kept(cache)
    tree = json.loads(entry.read_text())
    tree["fields"]["theta_deg"]["fields"]["min"] = 99.0  # a range whose min exceeds its max
    entry.write_text(json.dumps(tree))
    assert load_rig_cached("ttp").theta_deg == load_rig("ttp").theta_deg


def test_an_unwritable_cache_is_passed_over(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # a file, not a folder
    assert load_rig_cached("ttp") == load_rig("ttp")


def test_cts_ik_from_the_cache_loads_neither_yaml_nor_the_rig_models(tmp_path):
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    code = (
        "import sys\nfrom campaign.cli import main\n"
        "try:\n    main(['ik', '--x', '20', '--y', '-10', '--alpha', '2', '--json'])\n"
        "except SystemExit:\n    pass\n"
        "print([m for m in ('yaml', 'schemas.rig', 'numpy') if m in sys.modules], file=sys.stderr)"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        for _ in range(2)
    ]
    assert runs[0].stdout == runs[1].stdout and '"dx_steps": 6277' in runs[0].stdout
    assert runs[0].stderr.split("\n")[-2] == "['yaml', 'schemas.rig']"  # validated, then kept
    assert runs[1].stderr.split("\n")[-2] == "[]"
