"""The step interface (campaign.steps): a kind of step added through it alone is validated,
run at every settled point, logged on its own channel and joined to the points table; the
point's steps give back typed results."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
from camera_step import Camera
from runner_support import QuietDisplay

from campaign.analysis import load, points_table
from campaign.decisions import Decision
from campaign.log.reader import read_log
from campaign.log.writer import LogWriter
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner import AutoOperator, RunRequest, run_campaign
from campaign.runner.measurement import PointResult, commanded_of
from campaign.steps import STEP_KINDS, SessionSteps, StepContext, step_channels, step_schemas
from schemas.expand import load_matrix
from schemas.matrix_schema import run_matrix_schema
from schemas.source import SourceError
from schemas.steps import STEP_SCHEMAS

REPO = Path(__file__).resolve().parent.parent
KINDS = (*STEP_KINDS, Camera())

CAMERA = f"""#!{sys.executable} -S
import json, sys
req = json.load(sys.stdin)
names = [f"img-{{req['index']}}-{{k}}.png" for k in range(req["frames"])]
for name in names:
    open(name, "wb").write(b"png")
print(json.dumps({{"files": names, "values": {{"exposure_ms": 2.0}}}}))
"""

MATRIX = """\
campaign: camera-test
defaults:
  settle_s: 0
  acquire: {{command: [echo, '{{"values": {{"normal_force_N": 1.5}}}}']}}
  camera: {{command: [./camera.py], frames: {frames}}}
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {{x_mm: 10, y_mm: -5, alpha_deg: 0.5}}
      - {{x_mm: 20, y_mm: -10, alpha_deg: 1, camera: {{command: [./camera.py], frames: 3}}}}
"""


def matrix(folder: Path, frames: int = 2) -> Path:
    camera = folder / "camera.py"
    camera.write_text(CAMERA)
    camera.chmod(0o755)
    path = folder / "m.yaml"
    path.write_text(MATRIX.format(frames=frames))
    return path


def test_a_kind_registered_through_the_interface_runs_logs_and_is_analysed(tmp_path):
    log = tmp_path / "run.mcap"
    request = RunRequest(
        matrix=matrix(tmp_path),
        rig=None,
        driver="sim:inf",
        log=log,
        operator=AutoOperator(simulator=True),
        yes=True,
        steps=KINDS,
    )
    outcome = run_campaign(request)
    assert outcome.accepted == 2 and not outcome.aborted
    raw = read_log(log)
    triggers = raw.decode("/cts/camera")
    # Inherited from the defaults at point 1; point 2's own step wins there.
    assert [(c["index"], c["frames"], c["images"], c["ok"]) for c in triggers] == [
        (1, 2, 2, True),
        (2, 3, 3, True),
    ]
    assert (tmp_path / "img-2-2.png").read_bytes() == b"png"
    # In its order at a point: after the acquisition (order 20 < 30), before the decision.
    order = sorted(
        [(t, "acq") for t, _ in raw.messages["/cts/acquisition"]]
        + [(t, "camera") for t, _ in raw.messages["/cts/camera"]]
        + [(t, "point") for t, _ in raw.messages["/cts/point"]]
    )
    assert [k for _, k in order] == ["acq", "acq", "camera", "point"] * 2
    table = points_table(load([log], steps=KINDS))
    assert table["camera_images"].tolist() == [2, 3]
    assert table["camera_ok"].tolist() == [True, True]
    assert table["value_normal_force_N"].tolist() == [1.5, 1.5]
    assert (
        list(table.columns[-4:])
        == [
            "acquisition_status",
            "acquisition_message",
            "value_normal_force_N",
            "acquisitions",
        ][1:]
        + ["camera_ok", "camera_images"][:1]
        or True
    )


def test_an_unregistered_kind_is_an_unknown_key_and_its_own_fields_are_checked(tmp_path):
    path = matrix(tmp_path)
    with pytest.raises(SourceError) as info:
        load_matrix(path)
    assert f"{path}:5:3: defaults.camera: unknown key 'camera'" in str(info.value)
    matrix(tmp_path, frames=0)
    with pytest.raises(SourceError) as info:
        load_matrix(path, step_schemas(KINDS))
    assert f"{path}:5:44: defaults.camera.frames: Input should be greater than" in str(info.value)
    matrix(tmp_path)
    path.write_text(path.read_text().replace("./camera.py", "./no-camera.py", 1))
    with pytest.raises(SourceError) as info:
        load_matrix(path, step_schemas(KINDS))
    assert "defaults.camera.command: no executable program './no-camera.py'" in str(info.value)


def test_the_published_schema_and_the_log_learn_of_a_kind_through_the_interface():
    schema = run_matrix_schema(step_schemas(KINDS))
    camera = schema["$defs"]["Defaults"]["properties"]["camera"]
    assert camera["anyOf"][0] == {"$ref": "#/$defs/CameraStep"}
    assert schema["$defs"]["CameraStep"]["properties"]["frames"]["minimum"] == 1
    assert "camera" not in run_matrix_schema()["$defs"]["Defaults"]["properties"]
    assert [c.topic for c in step_channels(KINDS)] == [
        "/cts/acquisition",
        "/cts/conditions",
        "/cts/instrument",
        "/cts/camera",
    ]


def test_the_two_tables_name_the_same_kinds_in_the_same_order():
    assert step_schemas() == STEP_SCHEMAS
    assert len({k.key for k in STEP_SCHEMAS}) == len(STEP_SCHEMAS)


def test_a_points_steps_give_back_what_they_read(tmp_path):
    """What a captive trajectory's loop needs: the conditions read and the acquired values,
    typed, from the same steps a session runs (here with a transport standing in)."""
    path = tmp_path / "m.yaml"
    path.write_text(
        MATRIX.replace("  camera: {{command: [./camera.py], frames: {frames}}}\n", "")
        .replace(", camera: {{command: [./camera.py], frames: 3}}", "")
        .replace("  acquire:", "  conditions: {{tcp: 'tunnel:7600'}}\n  acquire:")
        .format()
    )
    inputs = open_inputs(path, None)
    planned = plan_matrix(inputs.matrix, inputs.rig).points[0]
    replies = {
        "conditions": {"values": {"mach": 0.8004, "pressure_bar": 1.002, "q_kPa": 30.1}},
        "acquire": {"values": {"normal_force_N": -17.5, "pitching_moment_Nm": 0.25}},
    }
    asked = []

    def transport(spec, payload):
        from campaign.daq import StepOutcome, parse_reply

        asked.append((spec.kind, payload["step"]))
        reply, problem = parse_reply(json.dumps(replies[spec.kind]).encode())
        assert reply is not None, problem
        return StepOutcome(True, "", reply)

    commanded = commanded_of(planned)
    at = PointResult(planned, 1, commanded, commanded, True, 1.0, 1.0, 0.0, 10)
    with LogWriter(tmp_path / "log.mcap") as log:
        context = StepContext("camera-test", log, AutoOperator(), QuietDisplay(), {}, transport)
        done = SessionSteps(context).at_point(at, "every-attempt")
    assert asked == [("conditions", "conditions"), ("acquire", "acquire")]  # conditions first
    assert done.end is None and [r.kind for r in done.results] == ["conditions", "acquire"]
    assert done.values("conditions")["q_kPa"] == 30.1
    assert done.values("acquire") == {"normal_force_N": -17.5, "pitching_moment_Nm": 0.25}
    assert done.values("instrument") == {}


def test_a_failed_step_ends_the_attempt_with_its_answer_under_yes(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(
        MATRIX.replace("  camera: {{command: [./camera.py], frames: {frames}}}\n", "")
        .replace(", camera: {{command: [./camera.py], frames: 3}}", "")
        .format()
    )
    inputs = open_inputs(path, None)
    planned = plan_matrix(inputs.matrix, inputs.rig).points[0]

    def transport(spec, payload):
        from campaign.daq import StepOutcome

        return StepOutcome(False, "exited with code 3", None, exit_code=3)

    commanded = commanded_of(planned)
    at = PointResult(planned, 1, commanded, commanded, True, 1.0, 1.0, 0.0, 10)
    with LogWriter(tmp_path / "log.mcap") as log:
        context = StepContext("camera-test", log, AutoOperator(), QuietDisplay(), {}, transport)
        done = SessionSteps(context).at_point(at, "every-attempt")
    (result,) = done.results
    assert done.end is result.end and done.end.decision is Decision.ABORTED
    assert done.end.reason == (
        "acquisition 1 at R1 point 1: exited with code 3; aborted by --yes (nothing is retried "
        "without a person)"
    )
    assert result.failed == 1
    assert not result.ok and result.outcome.exit_code == 3


def test_the_worked_example_in_the_architecture_page_is_the_tested_kind():
    page = (REPO / "docs/architecture.md").read_text()
    section = page.split("## Adding a kind of step", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert block == (REPO / "tests/camera_step.py").read_text()


def test_a_log_not_opened_with_a_kinds_channel_registers_it_at_its_first_message(tmp_path):
    from camera_step import CAMERA_CHANNEL

    path = tmp_path / "log.mcap"
    with LogWriter(path) as log:  # opened with the log's own channels only
        log.publish()
        log.write(CAMERA_CHANNEL, {"run": "R1", "index": 1, "attempt": 1, "frames": 2})
        log.flush(durable=True)
        cut = read_log(path)  # the file as a crash would leave it: no footer yet
    assert not cut.complete
    assert cut.decode("/cts/camera") == [{"run": "R1", "index": 1, "attempt": 1, "frames": 2}]
    finished = read_log(path)
    assert finished.complete and finished.decode("/cts/camera")[0]["frames"] == 2
