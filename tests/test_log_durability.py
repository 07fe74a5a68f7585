"""The campaign log: a normal MCAP file when finished, readable up to the last record when not."""

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from campaign.log.channels import POINT, SAMPLE
from campaign.log.reader import read_log
from campaign.log.writer import LogWriter


def sample(i):
    return {
        "run": "R",
        "index": 1,
        "attempt": 1,
        "phase": "move",
        "dx_counts": 2000 + i,
        "dyf_counts": 32768,
        "dym_counts": 32768,
        "dx_mm": i * 0.005,
        "dyf_mm": 0.0,
        "dym_mm": 0.0,
    }


def decision(k):
    pose = {"x_mm": k, "y_mm": 0.0, "alpha_deg": 0.0, "dx_mm": k, "dyf_mm": 0.0, "dym_mm": 0.0}
    return {
        "run": "R",
        "index": k,
        "attempt": 1,
        "decision": "accepted",
        "mach": 0.8,
        "pressure_bar": 1.0,
        "theta_deg": 0.0,
        "commanded": pose,
        "measured": pose,
        "in_tolerance": True,
        "note": f"n{k}",
    }


def write_campaign(path, decisions=12, samples_per_point=40):
    """A log as the runner writes it; returns the file size after each durable decision."""
    sizes = []
    with LogWriter(path) as log:
        log.metadata("cts", {"campaign": "c"})
        log.attach("matrix.yaml", b"campaign: c\n")
        log.publish()
        for k in range(1, decisions + 1):
            for i in range(samples_per_point):
                log.write(SAMPLE, sample(i))
            log.write_durable(POINT, decision(k))
            sizes.append(path.stat().st_size)
    return sizes


def test_finished_log_is_standard_mcap(tmp_path):
    path = tmp_path / "a.mcap"
    write_campaign(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = [ch.topic for _, ch, _ in reader.iter_messages()]
        summary = reader.get_summary()
    assert topics.count("/cts/point") == 12 and topics.count("/cts/samples") == 480
    assert {s.name for s in summary.schemas.values()} >= {"cts.PointDecision", "foxglove.Log"}
    raw = read_log(path)
    assert raw.complete and raw.recovery_note == "finished cleanly"
    assert [d["note"] for d in raw.decode("/cts/point")] == [f"n{k}" for k in range(1, 13)]
    assert len(raw.decode("/cts/samples")) == 480
    assert raw.metadata["cts"] == {"campaign": "c"}
    assert raw.attachments["matrix.yaml"] == b"campaign: c\n"


def test_a_log_exists_under_its_name_only_once_its_header_is_on_disk(tmp_path):
    path = tmp_path / "a.mcap"
    log = LogWriter(path)
    log.metadata("cts", {"campaign": "c", "resumes": "earlier.mcap"})
    partial = tmp_path / "a.mcap.partial"
    assert not path.exists() and partial.exists()  # killed now: nothing under the name
    log.publish()
    assert path.exists() and not partial.exists()
    raw = read_log(path)  # still being written, as after a crash: the header is there
    assert raw.metadata["cts"]["resumes"] == "earlier.mcap"
    log.close()
    assert read_log(path).complete


def test_a_partial_log_left_by_a_kill_is_named_when_the_name_is_used_again(tmp_path):
    path = tmp_path / "a.mcap"
    (tmp_path / "a.mcap.partial").write_bytes(b"\x89MCAP0\r\n")
    with pytest.raises(FileExistsError, match="killed while it started"):
        LogWriter(path)


def test_never_overwrites_an_earlier_log(tmp_path):
    path = tmp_path / "a.mcap"
    write_campaign(path, decisions=1)
    with pytest.raises(FileExistsError):
        LogWriter(path)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "full.mcap"
    sizes = write_campaign(path)
    return path.read_bytes(), sizes


@settings(max_examples=200)
@given(cut=st.integers(min_value=0, max_value=10**9))
def test_cut_anywhere_keeps_every_decision_written_before(written, tmp_path_factory, cut):
    data, sizes = written
    cut = 8 + cut % (len(data) - 8)
    path = tmp_path_factory.mktemp("cut") / "cut.mcap"
    path.write_bytes(data[:cut])
    raw = read_log(path)  # never raises
    notes = [d["note"] for d in raw.decode("/cts/point")]
    durable = sum(1 for s in sizes if s <= cut)
    assert notes == [f"n{k}" for k in range(1, len(notes) + 1)]  # a prefix, in order
    assert len(notes) >= durable  # nothing made durable before the cut is lost
    assert not raw.complete or cut == len(data)
    assert raw.bytes_read <= cut


@pytest.mark.parametrize("finished", [True, False], ids=["finished", "cut-off"])
def test_a_corrupt_chunk_is_said_with_what_it_held_and_the_rest_is_read(
    written, tmp_path, finished
):
    data, sizes = written
    damaged = bytearray(data if finished else data[: sizes[-1]])
    middle = sizes[5] + 40  # inside the chunk written for decision 7
    damaged[middle] ^= 0xFF
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(damaged))
    raw = read_log(path)
    notes = [d["note"] for d in raw.decode("/cts/point")]
    assert notes == [f"n{k}" for k in (*range(1, 7), *range(8, 13))]
    assert raw.complete == finished
    [lost] = raw.lost
    assert lost.kind == "chunk" and lost.start == sizes[5]
    assert lost.held == {"/cts/point": 1, "/cts/markers": 1, "/cts/samples": 40}
    assert raw.may_lack("/cts/point") and not raw.may_lack("/cts/event")
    assert f"DAMAGED: chunk at bytes {sizes[5]:,}-" in raw.recovery_note
    assert "it held 1 /cts/markers, 1 /cts/point, 40 /cts/samples" in raw.recovery_note


def test_samples_reach_the_disk_within_the_flush_interval(tmp_path):
    path = tmp_path / "s.mcap"
    log = LogWriter(path, flush_interval_s=0.0)  # every write flushes
    log.publish()
    log.write(SAMPLE, sample(1))
    raw = read_log(path)  # the writer is still open: as after a crash
    assert [json.loads(d)["dx_counts"] for _, d in raw.messages["/cts/samples"]] == [2001]
    log.close()


@given(
    run=st.from_regex(r"[A-Za-z0-9._-]{1,12}", fullmatch=True),
    index=st.integers(1, 10**6),
    attempt=st.integers(1, 50),
    phase=st.sampled_from(["move", "settle"]),
    counts=st.tuples(*[st.integers(0, 65535)] * 3),
    mm=st.tuples(*[st.floats(-1e4, 1e4)] * 3),
)
def test_fast_sample_encoding_equals_json(run, index, attempt, phase, counts, mm):
    from campaign.log.channels import encode_sample

    expected = {
        "run": run,
        "index": index,
        "attempt": attempt,
        "phase": phase,
        "dx_counts": counts[0],
        "dyf_counts": counts[1],
        "dym_counts": counts[2],
        "dx_mm": mm[0],
        "dyf_mm": mm[1],
        "dym_mm": mm[2],
    }
    assert json.loads(encode_sample(run, index, attempt, phase, counts, mm)) == expected


def test_fast_sample_encoding_refuses_nan():
    from campaign.log.channels import encode_sample

    with pytest.raises(ValueError):
        encode_sample("R", 1, 1, "move", (0, 0, 0), (float("nan"), 0.0, 0.0))


@given(
    t=st.integers(0, 2**62),
    x=st.floats(-1e3, 1e3),
    y=st.floats(-1e3, 1e3),
    alpha=st.floats(-90, 90),
)
def test_fast_pose_encoding_is_a_foxglove_frame_transform(t, x, y, alpha):
    import math

    from campaign.log.channels import encode_pose

    half = math.radians(alpha) / 2
    assert json.loads(encode_pose(t, x, y, alpha)) == {
        "timestamp": {"sec": t // 10**9, "nsec": t % 10**9},
        "parent_frame_id": "cts_model_frame",
        "child_frame_id": "store",
        "translation": {"x": x / 1000, "y": y / 1000, "z": 0.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": -math.sin(half), "w": math.cos(half)},
    }


def test_a_log_cut_inside_its_closing_magic_is_not_finished(written, tmp_path):
    data, _ = written
    for cut in range(len(data) - 16, len(data) + 1):
        path = tmp_path / f"c{cut}.mcap"
        path.write_bytes(data[:cut])
        raw = read_log(path)
        assert raw.complete == (cut == len(data)), cut
        assert len(raw.decode("/cts/point")) == 12


@pytest.mark.parametrize("size", [0, 3, 7])
def test_a_log_killed_while_being_created_reads_as_empty(tmp_path, size):
    from campaign.log.reader import MAGIC

    path = tmp_path / "new.mcap"
    path.write_bytes(MAGIC[:size])
    raw = read_log(path)
    assert not raw.complete and raw.messages == {} and "opening magic" in raw.recovery_note


def test_a_flipped_bit_in_an_attachment_is_found_and_said(tmp_path, capsys):
    from campaign.cli import main

    log = tmp_path / "log.mcap"
    with pytest.raises(SystemExit):
        main(["run", "examples/quick-demo.yaml", "--driver", "sim:inf", "--yes", "--log", str(log)])
    capsys.readouterr()
    data = bytearray(log.read_bytes())
    at = data.index(b"position_mm: 0.05")
    data[at + len("position_mm: 0.0")] ^= 0x04  # '5' -> '1': tolerance 0.05 -> 0.01
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    raw = read_log(damaged)
    assert raw.complete  # the file itself is whole: only the attachment's checks catch it
    assert any("CRC does not match" in d for d in raw.damaged)
    assert any("sha256 differs" in d for d in raw.damaged)
    assert read_log(log).damaged == []
    with pytest.raises(SystemExit) as info:
        main(["analyze", str(damaged), "--format", "json"])
    out, err = capsys.readouterr()
    assert info.value.code in (0, None)
    assert "warning:" in err and "DAMAGED attachment matrix/quick-demo.yaml" in err
    summary = json.loads(out)
    assert "the log is damaged" in summary["plan_note"]
    # The damaged tolerance is not used: no point is newly out of tolerance.
    assert summary["out_of_tolerance"] == []
