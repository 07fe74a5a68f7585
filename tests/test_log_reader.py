"""The log reader on damaged and crafted logs (issue 26, items 8 and 16).

A damaged part never hides the rest: every readable record is read, what could not be
read is said with what it held, and a reader never claims a log is whole when a decision
may be missing. A crafted log gets one clear line and exit 2 from `cts analyze` and
`cts run --resume`, in bounded memory and time: a log is streamed, never read whole.
"""

from __future__ import annotations

import json
import struct
import subprocess
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest
from bounded_support import MEMORY_BYTES, ROOT, cts
from bounded_support import resume as resume_within
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_log_durability import decision, sample

from campaign.log.channels import ACQUISITION, EVENT, POINT, SAMPLE
from campaign.log.reader import MAGIC, LogFormatError, read_log
from campaign.log.writer import LogWriter

SECONDS = 60  # a bound, not a target: the big sparse files on a loaded machine


def write_log(path: Path, decisions: int = 6, finish: bool = True) -> list[int]:
    """A log as a session writes one: header, attachment, samples, durable decisions.
    Returns the file's size after each decision."""
    log = LogWriter(path)
    log.metadata("cts", {"campaign": "quick-demo", "resumes": ""})
    log.attach("matrix/m.yaml", b"campaign: quick-demo\n")
    log.publish()
    log.event("started", "campaign quick-demo")
    sizes = []
    for k in range(1, decisions + 1):
        for i in range(30):
            log.write(SAMPLE, sample(i))
        log.write_durable(POINT, decision(k))
        sizes.append(path.stat().st_size)
    if finish:
        log.close()
    else:
        log.flush(durable=True)
        log._file.close()  # as after kill -9: no summary, no footer
    return sizes


class Logs(dict[bool, tuple[bytes, list[int]]]):
    def __repr__(self) -> str:  # a failing example names the edits, not 40 kB of bytes
        return "<a finished and a cut-off log>"


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Logs:
    folder = tmp_path_factory.mktemp("base")
    out = Logs()
    for finish in (True, False):
        path = folder / f"{finish}.mcap"
        sizes = write_log(path, finish=finish)
        out[finish] = (path.read_bytes(), sizes)
    return out


def _mutate(data: bytes, edits: list[tuple[str, int, int]]) -> tuple[bytes, int]:
    """The bytes edited, and how much of the original at least is still there, unshifted by
    more than the insertions (a cut drops what follows it)."""
    out = bytearray(data)
    kept = len(data)
    for kind, at, n in edits:
        if not out:
            break
        at %= len(out)
        if kind == "flip":
            out[at] ^= 1 << (n % 8)
        elif kind == "zero":  # a sector the disk lost
            out[at : at + n] = bytes(len(out[at : at + n]))
        elif kind == "cut":
            del out[at:]
            kept = min(kept, at - 7 * len(edits))
        elif kind == "insert":
            out[at:at] = bytes([n % 256]) * (1 + n % 7)
        else:
            del out[at : at + 1 + n % 7]
    return bytes(out), kept


EDITS = st.lists(
    st.tuples(
        st.sampled_from(["flip", "flip", "flip", "zero", "cut", "insert", "delete"]),
        st.integers(0, 1 << 20),
        st.integers(1, 64),
    ),
    min_size=1,
    max_size=3,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(finished=st.booleans(), edits=EDITS)
def test_a_mutated_log_is_read_and_never_hides_a_lost_decision(
    logs: dict[bool, bytes], tmp_path_factory: pytest.TempPathFactory, finished: bool, edits
):
    path = tmp_path_factory.mktemp("m") / "m.mcap"
    original, sizes = logs[finished]
    data, kept = _mutate(original, edits)
    path.write_bytes(data)
    try:
        raw = read_log(path)
    except LogFormatError:
        assert not data.startswith(MAGIC)
        return
    notes = [d["note"] for d in raw.decode(POINT.topic)]  # never garbage: chunks have CRCs
    every = [f"n{k}" for k in range(1, 7)]
    assert notes == [n for n in every if n in notes]  # a subsequence, in order, no duplicate
    # Every decision before a cut is read, or the reader says one may be missing.
    whole = [f"n{k}" for k, size in enumerate(sizes, 1) if size <= kept]
    if not set(whole) <= set(notes):
        assert raw.may_lack(POINT.topic), (edits, raw.recovery_note)
    if raw.lost:
        assert "DAMAGED" in raw.recovery_note


def test_a_damaged_first_chunk_of_a_cut_off_log_keeps_its_channels(tmp_path):
    """The channel records are in the first chunk: the writer also names them in the
    metadata `cts.channels`, so the messages after damage to it still have their topics."""
    path = tmp_path / "cut.mcap"
    write_log(path, finish=False)
    data = bytearray(path.read_bytes())
    first = _chunks(bytes(data))[0]
    data[first + 60] ^= 0x20
    path.write_bytes(bytes(data))
    raw = read_log(path)
    assert [d["note"] for d in raw.decode(POINT.topic)] == [f"n{k}" for k in range(1, 7)]
    [lost] = raw.lost
    assert lost.kind == "chunk" and lost.start == first and not raw.may_lack(POINT.topic)


def _chunks(data: bytes) -> list[int]:
    pos, found = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 2:
            break
        if op == 6:
            found.append(pos)
        pos += 9 + length
    return found


def test_a_log_is_read_with_a_topic_filter_and_without_its_attachments(tmp_path):
    path = tmp_path / "a.mcap"
    write_log(path)
    raw = read_log(path, topics=(POINT.topic,), attachments=lambda name: False)
    assert set(raw.messages) == {POINT.topic} and len(raw.decode(POINT.topic)) == 6
    assert raw.attachments == {} and raw.complete
    assert (
        read_log(path, digest=True).sha256
        == __import__("hashlib").sha256(path.read_bytes()).hexdigest()
    )


# --- crafted logs, each in a subprocess under a memory and a time limit ---------------------


def refused(done: subprocess.CompletedProcess[str], *words: str) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("cts: "), done.stderr
    assert len([line for line in lines if line.startswith("cts: ")]) == 1, done.stderr
    for word in words:
        assert word in done.stderr


def resume(log: Path, folder: Path) -> subprocess.CompletedProcess[str]:
    return resume_within(log, folder, SECONDS)


def crafted(path: Path, *messages: tuple[str, bytes]) -> Path:
    with LogWriter(path) as writer:
        writer.metadata("cts", {"campaign": "quick-demo", "resumes": ""})
        writer.publish()
        for topic, payload in messages:
            channel = {POINT.topic: POINT, ACQUISITION.topic: ACQUISITION}[topic]
            writer.write(channel, payload)
    return path


GOOD = b'{"run": "D01", "index": 1, "attempt": 1, "decision": "accepted"}'
DEEP = b'{"run": "D01", "index": 1, "attempt": 1, "decision": ' + b"[" * 200_000
DEEP += b"]" * 200_000 + b"}"


@pytest.mark.parametrize(
    ("messages", "words"),
    [
        ([(POINT.topic, GOOD.replace(b'"index": 1', b'"index": Infinity'))], ["Infinity"]),
        ([(POINT.topic, GOOD.replace(b'"index": 1', b'"index": 1e400'))], ["is not a count"]),
        ([(POINT.topic, GOOD.replace(b'"index": 1', b'"index": 1.5'))], ["is not a count"]),
        ([(POINT.topic, GOOD.replace(b'"index": 1', b'"index": true'))], ["is not a count"]),
        ([(POINT.topic, DEEP)], ["nested too deeply"]),
        (
            [
                (
                    ACQUISITION.topic,
                    b'{"phase": "started", "run": "D01", "index": 1, "attempt": 1, '
                    b'"acquisition": Infinity}',
                )
            ],
            ["a /cts/acquisition message is malformed", "Infinity"],
        ),
    ],
    ids=["index-infinity", "index-1e400", "index-fraction", "index-bool", "deep", "acq-inf"],
)
def test_crafted_messages_are_refused_by_resume_and_analyze(tmp_path, messages, words):
    """In process: the resume's reading and the analysis (the command line is below)."""
    from campaign.analysis.load import AnalysisError, load
    from campaign.log.resume import ResumeError, read_prior

    log = crafted(tmp_path / "crafted.mcap", *messages)
    with pytest.raises(ResumeError) as refusal:
        read_prior(log)
    assert all(word in str(refusal.value) for word in words), refusal.value
    assert "damaged or was not written by cts" in str(refusal.value)
    try:
        load([log])
    except AnalysisError as exc:
        assert "\n" not in str(exc)


def test_a_crafted_message_gets_one_line_and_exit_2_from_the_command_line(tmp_path):
    log = crafted(
        tmp_path / "crafted.mcap", (POINT.topic, GOOD.replace(b": 1,", b": Infinity,", 1))
    )
    refused(resume(log, tmp_path), "a /cts/point decision is malformed", "Infinity is not JSON")
    assert not (tmp_path / "new.mcap").exists()
    analyzed = cts("analyze", str(log), seconds=SECONDS)
    assert analyzed.returncode in (0, 2) and "Traceback" not in analyzed.stderr, analyzed.stderr


def _sparse(path: Path, head: bytes, size: int) -> Path:
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(size)  # zeros the disk never stores
    return path


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _text(value: str) -> bytes:
    return struct.pack("<I", len(value)) + value.encode()


def _bomb_chunk() -> bytes:
    """A chunk that declares 2^62 bytes of records."""
    return _record(6, struct.pack("<QQQI", 0, 0, 1 << 62, 0) + _text("lz4") + struct.pack("<Q", 0))


def _zero_chunk() -> bytes:
    """An LZ4 bomb within the bound: 64 MiB of zeros, a few kilobytes compressed."""
    import lz4.frame

    records = bytes(64 << 20)
    data = lz4.frame.compress(records)
    head = struct.pack("<QQQI", 0, 0, len(records), zlib.crc32(records))
    return _record(6, head + _text("lz4") + struct.pack("<Q", len(data)) + data)


HEADER = _record(1, _text("cts") + _text("x"))


def _written(head: bytes) -> Callable[[Path], Path]:
    def build(path: Path) -> Path:
        path.write_bytes(MAGIC + HEADER + head)
        return path

    return build


@pytest.mark.parametrize(
    "build",
    [
        pytest.param(lambda p: _sparse(p, b"", 3 << 30), id="zero-filled-3GB"),
        pytest.param(
            lambda p: _sparse(p, MAGIC, 1536 << 20),
            id="magic-then-zeros-1.5GB",
            marks=pytest.mark.long_running,  # 1.5 GB searched twice: started first
        ),
        pytest.param(_written(_bomb_chunk()), id="chunk-declaring-2^62-bytes"),
        pytest.param(_written(_zero_chunk()), id="lz4-bomb-64MiB"),
        pytest.param(
            _written(struct.pack("<BQ", 9, 1 << 62) + bytes(64)), id="attachment-of-2^62-bytes"
        ),
        pytest.param(
            _written(_record(12, _text("cts") + struct.pack("<I", 1 << 31) + bytes(16))),
            id="metadata-map-of-2GB",
        ),
    ],
)
def test_crafted_files_get_one_line_and_exit_2_in_bounded_memory_and_time(tmp_path, build):
    """`cts run --resume` under a 1 GiB address space; `cts analyze` too where the file is
    larger than that (in process for the others: every bound is the reader's)."""
    from campaign.analysis.load import AnalysisError, load

    log = build(tmp_path / "crafted.mcap")
    refused(resume(log, tmp_path))
    assert not (tmp_path / "new.mcap").exists()
    if log.stat().st_size > MEMORY_BYTES:
        refused(cts("analyze", str(log), seconds=SECONDS))
    else:
        with pytest.raises(AnalysisError, match=r"not a cts campaign log|cannot read log"):
            load([log])


def test_a_crafted_log_with_a_valid_header_and_a_damaged_rest_needs_a_person(tmp_path):
    """The header is readable, the rest is not: the log cannot prove what was decided."""
    log = tmp_path / "crafted.mcap"
    meta = {"campaign": "quick-demo", "resumes": ""}
    body = b"".join(_text(k) + _text(v) for k, v in meta.items())
    log.write_bytes(
        MAGIC
        + HEADER
        + _record(12, _text("cts") + struct.pack("<I", len(body)) + body)
        + bytes(1000)  # opcode 0: no record
    )
    done = resume(log, tmp_path)
    refused(done, "cannot prove what was decided", "resume without --yes to decide")
    assert "DAMAGED" in done.stderr


def test_events_of_a_crafted_log_do_not_break_analyze(tmp_path):
    log = tmp_path / "events.mcap"
    with LogWriter(log) as writer:
        writer.metadata("cts", {"campaign": "quick-demo", "resumes": ""})
        writer.publish()
        writer.write(EVENT, b'{"kind": "started", "message": NaN, "level": "info"}')
        writer.write(EVENT, json.dumps({"kind": "x" * 10, "message": "m", "level": "i"}).encode())
    from campaign.analysis.load import AnalysisError, load

    try:
        load([log])
    except AnalysisError as exc:
        assert "does not match its schema" in str(exc) and "\n" not in str(exc)


@pytest.fixture(scope="module")
def campaign_log(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A real campaign's log, as `cts run` writes it (every channel, the attachments)."""
    from campaign.runner.operator import AutoOperator
    from campaign.runner.start import RunRequest, run_campaign

    path = tmp_path_factory.mktemp("run") / "run.mcap"
    run_campaign(
        RunRequest(
            matrix=ROOT / "examples" / "quick-demo.yaml",
            rig=None,
            driver="sim:inf",
            log=path,
            operator=AutoOperator(simulator=True),
            yes=True,
        )
    )
    return path.read_bytes()


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=EDITS)
def test_analyze_and_resume_of_a_mutated_log_give_data_or_one_error(
    campaign_log: bytes, tmp_path_factory: pytest.TempPathFactory, edits
):
    from campaign.analysis.load import AnalysisError, load
    from campaign.log.resume import ResumeError, read_prior

    path = tmp_path_factory.mktemp("m") / "m.mcap"
    path.write_bytes(_mutate(campaign_log, edits)[0])
    try:
        data = load([path])
        assert len(data.points) <= 4
    except AnalysisError as exc:
        assert str(exc) and "\n" not in str(exc)
    try:
        prior = read_prior(path)
        assert prior.decisions <= 4 and prior.done <= {("D01", k) for k in range(1, 5)}
    except ResumeError as exc:
        assert str(exc) and "\n" not in str(exc)
