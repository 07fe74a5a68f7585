"""Resuming a campaign never does an accepted point twice (issue 26, items 4 to 8).

The chain of logs is locked before it is read; a log already resumed knows it; each link
of the chain is checked against the sha256 the later log recorded; links are followed from
the real path; a damaged log that cannot prove what was decided is not resumed under --yes.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

from runner_support import NEAR, ScriptedOperator, write_matrix

from campaign.errors import CliFailure
from campaign.log.reader import read_log
from campaign.runner.operator import AutoOperator
from campaign.runner.start import RunRequest, run_campaign

ALL = {("R1", 1), ("R1", 2), ("R1", 3)}
POINTS = len(ALL)


def session(
    matrix: Path,
    log: Path,
    reviews: str = "",
    resume: Path | None = None,
    operator: object | None = None,
) -> tuple[int, str]:
    """One `cts run` in this process on sim:inf: reviews scripted ('a' accept, 'b' abort;
    none: --yes). Returns the exit code and the failure's message."""
    yes = operator is None and not reviews
    who = operator or (
        AutoOperator(name="t", simulator=True) if yes else ScriptedOperator(reviews=list(reviews))
    )
    request = RunRequest(
        matrix=matrix, rig=None, driver="sim:inf", log=log, operator=who, yes=yes, resume=resume
    )
    try:
        run_campaign(request)
    except CliFailure as exc:
        return exc.code, exc.message
    return 0, ""


def accepted(*logs: Path) -> list[tuple[str, int]]:
    return [
        (d["run"], d["index"])
        for log in logs
        for d in read_log(log).decode("/cts/point")
        if d["decision"] == "accepted"
    ]


def test_the_chain_is_locked_before_it_is_read_so_no_second_session_redoes_it(tmp_path):
    """B reads L1 and waits at "Resume with the changed inputs?"; A, resuming L1 with the
    logged inputs meanwhile, is refused at once instead of doing the points B then does."""
    matrix = write_matrix(tmp_path, NEAR)
    first = tmp_path / "L1.mcap"
    assert session(matrix, first, reviews="ab")[0] == 1  # one point accepted, then abort
    same = tmp_path / "same"
    same.mkdir()
    shutil.copy(matrix, same / "matrix.yaml")  # A's inputs: exactly the logged ones
    matrix.write_text(NEAR + "# a comment: B's inputs changed\n")
    seen: list[subprocess.CompletedProcess[str]] = []

    class B(ScriptedOperator):
        def confirm(self, question: str) -> bool:
            seen.append(
                subprocess.run(
                    [
                        *(sys.executable, "-m", "campaign", "run", str(same / "matrix.yaml")),
                        *("--driver", "sim:inf", "--yes", "--resume", str(first)),
                        *("--log", str(tmp_path / "A.mcap")),
                    ],
                    capture_output=True,
                    text=True,
                    timeout=120,
                    check=False,
                )
            )
            return super().confirm(question)

    code, message = session(matrix, tmp_path / "B.mcap", resume=first, operator=B())
    assert code == 0, message
    [a] = seen
    assert a.returncode == 2, a.stderr
    assert "in use by another cts session" in a.stderr and "nothing moved" in a.stderr
    assert not (tmp_path / "A.mcap").exists()
    done = accepted(first, tmp_path / "B.mcap")
    assert sorted(done) == sorted(ALL) and len(done) == POINTS  # none twice


def test_a_log_resumed_once_refuses_a_second_resume_and_names_the_newest(tmp_path):
    matrix = write_matrix(tmp_path, NEAR)
    first, second, third = (tmp_path / f"L{k}.mcap" for k in (1, 2, 3))
    assert session(matrix, first, reviews="ab")[0] == 1
    assert session(matrix, second, resume=first)[0] == 0
    assert sorted(accepted(first, second)) == sorted(ALL)
    # The same old log again: refused (under --yes and without it), the newest named.
    for reviews in ("", "aaaaa"):
        code, message = session(matrix, third, reviews=reviews, resume=first)
        assert code == 2 and f"{first} was resumed already, by {second}" in message
        assert f"--resume {second}" in message
        assert not third.exists()
    marker = tmp_path / "L1.mcap.resumed"
    assert [json.loads(line) for line in marker.read_text().splitlines()] == [str(second)]
    # Resuming the newest goes on (nothing is left to do), and L2 then knows it too.
    assert session(matrix, third, resume=second)[0] == 0 and accepted(third) == []
    code, message = session(matrix, tmp_path / "L4.mcap", resume=first)
    assert code == 2 and f"--resume {third}" in message  # followed to the very newest


def test_a_later_log_that_was_never_written_does_not_hold_its_earlier_log(tmp_path):
    """The marker is written before the later log exists: a session killed in between (or
    refused) leaves a name that no log answers to, and the earlier log resumes as before."""
    matrix = write_matrix(tmp_path, NEAR)
    first = tmp_path / "L1.mcap"
    assert session(matrix, first, reviews="ab")[0] == 1
    other = tmp_path / "other.mcap"  # a log that resumes nothing
    assert session(matrix, other)[0] == 0
    (tmp_path / "L1.mcap.resumed").write_text(
        json.dumps(str(tmp_path / "never.mcap")) + "\n" + json.dumps(str(other)) + "\n" + '"tor'
    )
    code, message = session(matrix, tmp_path / "L2.mcap", resume=first)
    assert code == 0, message
    assert sorted(accepted(first, tmp_path / "L2.mcap")) == sorted(ALL)


def test_a_replaced_earlier_log_fails_the_recorded_sha256(tmp_path):
    matrix = write_matrix(tmp_path, NEAR)
    first, second = tmp_path / "L1.mcap", tmp_path / "L2.mcap"
    assert session(matrix, first, reviews="ab")[0] == 1  # R1/1 accepted
    assert session(matrix, second, reviews="ab", resume=first)[0] == 1  # R1/2 accepted
    recorded = read_log(second).metadata["cts"]["resumes_sha256"]
    assert recorded == read_log(first, digest=True).sha256
    # L1 replaced by another log of the same campaign (it accepted nothing).
    impostor = tmp_path / "impostor.mcap"
    assert session(matrix, impostor, reviews="b")[0] == 1
    os.replace(impostor, first)
    code, message = session(matrix, tmp_path / "L3.mcap", resume=second)
    assert code == 2, message
    assert f"{first} is not the log {second} resumed: its sha256 differs" in message
    assert not (tmp_path / "L3.mcap").exists()


def test_a_resume_through_a_link_follows_the_chain_from_the_real_folder(tmp_path):
    matrix = write_matrix(tmp_path, NEAR)
    real, elsewhere = tmp_path / "real", tmp_path / "elsewhere"
    real.mkdir()
    elsewhere.mkdir()
    assert session(matrix, real / "L1.mcap", reviews="ab")[0] == 1  # R1/1
    assert session(matrix, real / "L2.mcap", reviews="ab", resume=real / "L1.mcap")[0] == 1
    # Beside the link, another L1.mcap of the campaign: nothing accepted in it.
    assert session(matrix, elsewhere / "L1.mcap", reviews="b")[0] == 1
    (elsewhere / "link.mcap").symlink_to(real / "L2.mcap")
    new = tmp_path / "L3.mcap"
    code, message = session(matrix, new, resume=elsewhere / "link.mcap")
    assert code == 0, message
    done = accepted(real / "L1.mcap", real / "L2.mcap", new)
    assert sorted(done) == sorted(ALL) and len(done) == POINTS
    meta = read_log(new).metadata["cts"]
    assert meta["resumes"] == "real/L2.mcap"
    assert meta["resumes_sha256"] == read_log(real / "L2.mcap", digest=True).sha256


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every chunk record of a finished log, in order."""
    pos, chunks = 8, []
    while pos < len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 2:
            break
        if op == 6:
            chunks.append((pos, length))
        pos += 9 + length
    return chunks


def test_a_flipped_bit_in_a_finished_log_loses_only_its_chunk(tmp_path):
    """The first chunk (before any decision) and offset 9000: every decision is still
    read, and a resume under --yes has nothing left to do; a chunk holding a decision: the
    log cannot prove what was decided, and --yes refuses."""
    matrix = write_matrix(tmp_path, NEAR)
    log = tmp_path / "L1.mcap"
    assert session(matrix, log)[0] == 0
    data = log.read_bytes()
    chunks = _chunks(data)
    for n, at in enumerate((chunks[0][0] + 100, 9000)):
        flipped = bytearray(data)
        flipped[at] ^= 0x01
        damaged = tmp_path / f"flip{n}.mcap"
        damaged.write_bytes(bytes(flipped))
        raw = read_log(damaged)
        assert len(raw.decode("/cts/point")) == POINTS and raw.lost
        assert not raw.may_lack("/cts/point"), raw.recovery_note
        assert raw.ending.startswith("completed")
        code, message = session(matrix, tmp_path / f"R{n}.mcap", resume=damaged)
        assert code == 0, message
        assert accepted(tmp_path / f"R{n}.mcap") == []
    decided = next(
        (offset, length)
        for offset, length in chunks
        if b'"decision":"accepted"' in read_chunk(data, offset, length)
    )
    flipped = bytearray(data)
    flipped[decided[0] + decided[1] // 2] ^= 0x10
    damaged = tmp_path / "lost-decision.mcap"
    damaged.write_bytes(bytes(flipped))
    raw = read_log(damaged)
    assert raw.may_lack("/cts/point") and len(raw.decode("/cts/point")) < POINTS
    [part] = raw.lost
    assert part.held is not None and part.held.get("/cts/point", 0) >= 1
    code, message = session(matrix, tmp_path / "R.mcap", resume=damaged)
    assert code == 2 and "cannot prove what was decided" in message, message
    assert "resume without --yes to decide" in message and not (tmp_path / "R.mcap").exists()
    # With a person deciding: shown, asked, and the lost point done again.
    asked = ScriptedOperator(reviews=["a"] * POINTS)
    code, message = session(matrix, tmp_path / "R.mcap", resume=damaged, operator=asked)
    assert code == 0, message
    assert any("damaged where decisions may have been" in q for q in asked.asked)
    assert sorted(accepted(damaged, tmp_path / "R.mcap")) == sorted(ALL)


def read_chunk(data: bytes, offset: int, length: int) -> bytes:
    import lz4.frame

    body = data[offset + 9 : offset + 9 + length]
    (name_length,) = struct.unpack_from("<I", body, 28)
    start = 32 + name_length + 8
    return bytes(lz4.frame.decompress(body[start:]))


def test_the_analysis_warns_of_two_logs_that_resume_one(tmp_path):
    """Logs left by two resumes of one log before a log knew it was resumed (older cts)."""
    from campaign.analysis.load import load
    from campaign.analysis.stats import summarize

    matrix = write_matrix(tmp_path, NEAR)
    first, second, third = (tmp_path / f"L{k}.mcap" for k in (1, 2, 3))
    assert session(matrix, first, reviews="ab")[0] == 1
    assert session(matrix, second, resume=first)[0] == 0
    (tmp_path / "L1.mcap.resumed").unlink()  # as an older cts left it: no marker
    assert session(matrix, third, resume=first)[0] == 0
    warnings = summarize(load([first, second, third])).warnings
    assert any(
        f"2 of these logs resume {first}: the campaign was resumed twice" in w for w in warnings
    )
