"""Bounded work on any input: bombs, special files, huge or odd files get one clear line and
exit 2, within a memory and time bound (each run in a subprocess with resource limits)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from bounded_support import ROOT, cts, resume

SECONDS = 20

RUN = """\
campaign: x
runs:
  - id: A
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
"""


def refused(done: subprocess.CompletedProcess, *words: str) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert 1 <= len(lines) <= 101 and all(line.startswith("cts: ") for line in lines)
    for word in words:
        assert word in done.stderr


def alias_bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for k in range(1, levels):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def merge_bomb(levels: int = 10) -> str:
    lines = ["m0: &m0 {x: 1, y: 2}"]
    for k in range(1, levels):
        lines.append(f"m{k}: &m{k} {{<<: [" + ", ".join([f"*m{k - 1}"] * 8) + "]}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (alias_bomb(), ("repeated values", "aliases or merge keys")),
        (merge_bomb(), ("repeated values",)),
        ("campaign: x\nruns: &r [*r]\n", ("nested deeper than",)),
        # libyaml >= 0.2.5 stops at its own depth of 1,000, older ones leave it to ours
        ("[" * 5000 + "]" * 5000 + "\n", ("nest",)),
        (RUN + "      - {x_mm: " + "9" * 5000 + ", y_mm: 0, alpha_deg: 0}\n", ("5,000 digits",)),
        (
            RUN
            + "      - grid: {x_mm: {start: 0, stop: 10, step: 1e-300}, y_mm: 0, alpha_deg: 0}\n",
            ("about 10^301 points", "more than the limit"),
        ),
    ],
    ids=[
        "alias-bomb",
        "merge-bomb",
        "recursive-alias",
        "deep-nesting",
        "huge-integer",
        "tiny-grid-step",
    ],
)
def test_a_matrix_beyond_a_bound_is_refused_quickly(tmp_path, text, words):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(text)
    refused(cts("validate", str(matrix)), *words)


PURE_PYTHON_LOAD = """
import sys, yaml
del yaml.CSafeLoader  # as on a machine whose PyYAML was built without libyaml
from schemas.source import SourceError, load_yaml
try:
    load_yaml(sys.stdin.read(), "m.yaml")
except SourceError as exc:
    print(exc)
"""


@pytest.mark.parametrize("depth", [40, 5000])
def test_deep_nesting_is_refused_without_libyaml_too(depth):
    done = subprocess.run(
        [sys.executable, "-c", PURE_PYTHON_LOAD],
        input="[" * depth + "]" * depth,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=SECONDS,
        check=False,
    )
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    assert "nested deeper than 32 levels" in done.stdout


@pytest.mark.parametrize("command", ["validate", "plan", "envelope"])
def test_a_special_file_as_the_matrix_is_refused_before_reading(tmp_path, command):
    extra = ["--png", str(tmp_path / "e.png")] if command == "envelope" else []
    refused(cts(command, "/dev/zero", *extra), "not a regular file (a character device)")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    refused(cts(command, str(fifo), *extra), "not a regular file (a FIFO)")


def test_special_csvs_and_rig_files_are_refused(tmp_path):
    (tmp_path / "loop1.csv").symlink_to(tmp_path / "loop2.csv")
    (tmp_path / "loop2.csv").symlink_to(tmp_path / "loop1.csv")
    (tmp_path / "zero.csv").symlink_to("/dev/zero")
    for name, words in (("zero.csv", "a character device"), ("loop1.csv", "symbolic links")):
        matrix = tmp_path / "m.yaml"
        matrix.write_text(RUN + f"      - csv: {name}\n")
        refused(cts("validate", str(matrix)), words)
    matrix.write_text(RUN + "      - {x_mm: 0, y_mm: 0, alpha_deg: 0}\n")
    refused(cts("validate", str(matrix), "--rig", "/dev/zero"), "rig file not a regular file")


def test_a_huge_malformed_csv_is_cut_short_with_a_count(tmp_path):
    with (tmp_path / "bad.csv").open("w") as f:
        f.write("x_mm,y_mm,alpha_deg\n")
        f.write("a,b\n" * 300_000)
    matrix = tmp_path / "m.yaml"
    matrix.write_text(RUN + "      - csv: bad.csv\n")
    done = cts("validate", str(matrix))
    refused(done, "more than 50 problems: the rest of the file is not read")
    assert done.stderr.count("expected 3 fields") == 50


def test_a_csv_with_more_rows_than_any_matrix_is_refused_from_its_rows(tmp_path):
    with (tmp_path / "big.csv").open("w") as f:
        f.write("x_mm,y_mm,alpha_deg\n")
        f.write("0,0,0\n" * 100_002)
    matrix = tmp_path / "m.yaml"
    matrix.write_text(RUN + "      - csv: big.csv\n")
    refused(cts("validate", str(matrix)), "more than 100,000 rows")


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path):
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbfx_mm,y_mm,alpha_deg\n0,0,0\n10,-5,0\n")
    matrix = tmp_path / "m.yaml"
    matrix.write_text(RUN + "      - csv: bom.csv\n")
    done = cts("validate", str(matrix))
    assert done.returncode == 0, done.stderr
    assert "2 points" in done.stdout


def test_special_files_as_logs_are_refused(tmp_path):
    fifo = tmp_path / "fifo.mcap"
    os.mkfifo(fifo)
    for log, words in (
        ("/dev/zero", "a character device"),
        (str(fifo), "a FIFO"),
        (str(tmp_path), "a directory"),
    ):
        refused(cts("analyze", log), words)
    resumed = resume(Path("/dev/zero"), tmp_path)
    refused(resumed, "a character device")
    assert not (tmp_path / "new.mcap").exists()


@pytest.mark.parametrize(
    "payload",
    [b'{"index": 1}', b'{"run": "\xff\xfe", "index": 1}', b"not json at all"],
    ids=["missing-keys", "bad-utf8", "not-json"],
)
def test_crafted_logs_get_one_line_from_analyze_and_resume(tmp_path, payload):
    from campaign.log import POINT, LogWriter

    log = tmp_path / "crafted.mcap"
    with LogWriter(log) as writer:
        writer.metadata("cts", {"campaign": "quick-demo", "resumes": ""})
        writer.publish()
        writer.write(POINT, payload)
    analyzed = cts("analyze", str(log))
    assert analyzed.returncode in (0, 2) and "Traceback" not in analyzed.stderr
    resumed = resume(log, tmp_path)
    refused(resumed, "a /cts/point decision is malformed", "damaged or was not written by cts")
    if payload == b"not json at all":
        refused(analyzed, "does not match its schema")
