"""A disk that fills (or a file-size limit) while `cts run` logs: the movers stop, one line
says what the log keeps and how to go on on another disk, exit 1, no traceback."""

import errno
import math
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from runner_support import NEAR, QuietDisplay, ScriptedOperator, write_matrix

from campaign.cli import main
from campaign.log.reader import read_log
from campaign.log.writer import LogFailed, LogWriter, _LogFile
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner.session import RunOptions, Session
from drivers.host import HostDriver
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams

REPO = Path(__file__).resolve().parent.parent
HZ = "2"  # few samples: the tests are about where the disk fills, not about sampling
POINTS = [("R1", 1), ("R1", 2), ("R1", 3)]


class DiskFills:
    """The log's file refuses its `at`-th write (counted from 1) and every later one."""

    def __init__(self, monkeypatch, at: int | None) -> None:
        self.at, self.writes = at, 0
        original = _LogFile.write

        def write(file, data):
            self.writes += 1
            if self.at is not None and self.writes >= self.at:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return original(file, data)

        monkeypatch.setattr(_LogFile, "write", write)


def accepted(path):
    return [
        (d["run"], d["index"])
        for d in read_log(path).decode("/cts/point")
        if d["decision"] == "accepted"
    ]


def run_cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def test_the_session_stops_the_movers_and_keeps_every_decision_before(tmp_path, monkeypatch):
    """The disk fills at the first write of the session, at its last, and between."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # ~15 ms each here; bytes are tested
    inputs = open_inputs(write_matrix(tmp_path, NEAR), None)
    plan = plan_matrix(inputs.matrix, inputs.rig)
    counter = DiskFills(monkeypatch, None)

    def session(folder):
        link = sim_link(inputs.rig, math.inf, SimParams(initial_mm=inputs.rig.park_mm))
        driver = HostDriver(link, inputs.rig)
        driver.connect()
        with LogWriter(folder / "log.mcap") as log:
            log.publish()  # as after the header
            opened = counter.writes
            outcome = Session(
                inputs=inputs,
                plan=plan,
                driver=driver,
                log=log,
                operator=ScriptedOperator(),
                display=QuietDisplay(),
                options=RunOptions(sample_hz=float(HZ)),
            ).run()
            ran = counter.writes
        return outcome, driver, opened, ran

    _, _, opened, ran = session(tmp_path)
    assert ran - opened > 20
    for at in range(opened + 1, ran + 1, (ran - opened) // 10):
        folder = tmp_path / str(at)
        folder.mkdir()
        counter.writes, counter.at = 0, at
        outcome, driver, _, _ = session(folder)
        counter.at = None
        assert outcome.aborted and isinstance(outcome.log_failed, LogFailed)
        assert outcome.reason == "the log could not be written: No space left on device"
        assert not driver.status().moving
        raw = read_log(folder / "log.mcap")
        assert not raw.complete  # cut at its last complete write: nothing torn after it
        decisions = raw.decode("/cts/point")
        # Every decision the session counted as saved is in the log (the last one may
        # have reached the disk just before the failed write).
        assert len(decisions) == outcome.saved
        if decisions:
            d = decisions[-1]
            assert outcome.last_saved == f"{d['run']} point {d['index']}: {d['decision']}"


def clean_writes(tmp_path, monkeypatch, capsys, matrix):
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # ~15 ms each here; bytes are tested
    counter = DiskFills(monkeypatch, None)
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--sample-hz",
        HZ,
        "--log",
        str(tmp_path / "clean.mcap"),
    )
    assert code == 0, err
    return counter


def test_cts_run_says_what_was_saved_and_resumes_on_another_disk(tmp_path, monkeypatch, capsys):
    matrix = write_matrix(tmp_path, NEAR)
    counter = clean_writes(tmp_path, monkeypatch, capsys, matrix)
    log = tmp_path / "full.mcap"
    durable = LogWriter.write_durable

    def write_durable(writer, channel, payload):
        durable(writer, channel, payload)
        if payload.get("index") == 2:  # the disk fills just after point 2 was decided
            counter.at = counter.writes + 1

    monkeypatch.setattr(LogWriter, "write_durable", write_durable)
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--sample-hz",
        HZ,
        "--log",
        str(log),
    )
    counter.at = None
    monkeypatch.setattr(LogWriter, "write_durable", durable)
    done = accepted(log)
    assert done == [("R1", 1), ("R1", 2)]
    run, index = done[-1]
    assert code == 1
    assert err == (
        "cts: the log could not be written (No space left on device): the movers are "
        f"stopped; {log} keeps this session's {len(done)} decisions up to {run} point "
        f"{index}: accepted; continue on another disk with: cts run {matrix} --resume {log} "
        f"--log OTHER_DISK/full.mcap\n"
    )
    other = tmp_path / "other"
    other.mkdir()
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--resume",
        str(log),
        "--log",
        str(other / "full.mcap"),
    )
    assert code == 0, err
    assert sorted(done + accepted(other / "full.mcap")) == POINTS


def test_a_disk_full_while_the_header_is_written_leaves_nothing(tmp_path, monkeypatch, capsys):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    counter = DiskFills(monkeypatch, None)
    LogWriter(tmp_path / "opened.mcap").close()
    (tmp_path / "opened.mcap").unlink()
    counter.writes, counter.at = 0, counter.writes  # the last write of the header
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 1
    assert err == (
        f"cts: cannot write the log {log} (No space left on device): nothing moved and "
        "nothing was saved; run again with --log on another disk\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["matrix.yaml"]


def _limit(size: int):
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed

    return preexec


def test_a_real_file_size_limit_in_a_child_process(tmp_path, monkeypatch, capsys):
    """RLIMIT_FSIZE makes the kernel refuse the log's writes (EFBIG) as a full disk would."""
    matrix = write_matrix(tmp_path, NEAR)
    sizes = {}  # in this process first: how big the log is once each point is decided
    durable = LogWriter.write_durable

    def write_durable(writer, channel, payload):
        durable(writer, channel, payload)
        sizes.setdefault(payload.get("index"), writer._file.size)

    monkeypatch.setattr(LogWriter, "write_durable", write_durable)
    clean_writes(tmp_path, monkeypatch, capsys, matrix)
    limit = (sizes[1] + sizes[2]) // 2  # the kernel refuses the log during point 2
    args = [
        sys.executable,
        "-m",
        "campaign",
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--sample-hz",
        HZ,
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO)}  # this checkout's code, whatever is installed
    cut = subprocess.run(
        [*args, "--log", "cut.mcap"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=env,
        preexec_fn=_limit(limit),
    )
    assert cut.returncode == 1
    assert "Traceback" not in cut.stderr and len(cut.stderr.splitlines()) == 1
    assert cut.stderr.startswith("cts: the log could not be written (File too large): the ")
    assert "--resume cut.mcap --log OTHER_DISK/cut.mcap" in cut.stderr
    assert "keeps this session's 1 decision up to R1 point 1: accepted;" in cut.stderr
    assert (tmp_path / "cut.mcap").stat().st_size <= limit
    assert accepted(tmp_path / "cut.mcap") == [("R1", 1)]


def test_a_disk_full_at_the_logs_end_says_the_campaign_is_done(tmp_path, monkeypatch, capsys):
    matrix = write_matrix(tmp_path, NEAR)
    counter = clean_writes(tmp_path, monkeypatch, capsys, matrix)
    log = tmp_path / "run.mcap"
    counter.writes, counter.at = 0, counter.writes  # the summary and footer
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--sample-hz",
        HZ,
        "--log",
        str(log),
    )
    counter.at = None
    assert code == 1
    assert err == (
        "cts: the campaign is done but its log could not be finished (No space left on "
        f"device): {log} keeps all 3 decisions of this session and reads as cut off by a "
        "crash\n"
    )
    raw = read_log(log)
    assert not raw.complete and accepted(log) == POINTS


def test_write_syncing_is_on_disk_at_wait_and_a_refused_fsync_fails_the_log(tmp_path, monkeypatch):
    """A trajectory pose's record: out to the OS at once, its fsync on the log's one fsync
    thread; wait() returns once it is done, and an fsync the disk refuses ends the log
    there (LogFailed), on the caller's thread, before anything moves on."""
    from campaign.log.channels import TRAJECTORY

    synced = None  # counted once the header is on disk
    real_fsync = os.fsync

    def fsync(fd):
        if synced is not None and len(synced) == 2:
            raise OSError(errno.EIO, "Input/output error")
        real_fsync(fd)
        if synced is not None:
            synced.append(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    path = tmp_path / "t.mcap"
    with pytest.raises(LogFailed) as failed, LogWriter(path) as log:
        log.publish()  # as cts run does with its header
        synced = []
        for k in range(3):
            log.write_syncing(TRAJECTORY, {"kind": "end", "run": "T", "index": k}).wait()
            assert len(synced) == min(k + 1, 2)  # on disk when wait() returns
    assert failed.value.cause.errno == errno.EIO
    assert [r["index"] for r in read_log(failed.value.path).decode(TRAJECTORY.topic)] == [0, 1, 2]
