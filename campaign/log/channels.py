"""The channels of a campaign log and the JSON Schema of each (docs/log-format.md).

Every channel is JSON-encoded with a JSON Schema, so Foxglove shows the log as
it is; `/foxglove/log`, `/cts/pose`, `/cts/pose/commanded`, `/cts/frame`,
`/cts/scene` and `/cts/markers` use Foxglove's well-known schemas
(foxglove.Log, foxglove.FrameTransform, foxglove.SceneUpdate) for its Log and
3D panels, as Foxglove publishes them (`foxglove_schemas/`, vendored).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

from cts_core.kinematics import AXIS_NAMES, MOVER_FIELDS_MM, Movers3

_NUMBER = {"type": "number"}
_INT = {"type": "integer"}
_TEXT = {"type": "string"}
_POSE_MOVERS_FIELDS = ("x_mm", "y_mm", "alpha_deg", *MOVER_FIELDS_MM)
_POSE_MOVERS = {
    "type": "object",
    "properties": {k: _NUMBER for k in _POSE_MOVERS_FIELDS},
    "required": list(_POSE_MOVERS_FIELDS),
}
_NULLABLE_POSE = {"anyOf": [_POSE_MOVERS, {"type": "null"}]}
_POSE3 = {"type": "object", "properties": {k: _NUMBER for k in ("x_mm", "y_mm", "alpha_deg")}}
# The measured pose's standard uncertainty (cts_core.uncertainty.PoseUncertainty.as_json).
_UNCERTAINTY = {
    "anyOf": [
        {
            "type": "object",
            "properties": {
                **{k: _NUMBER for k in ("x_mm", "y_mm", "alpha_deg", "position_mm")},
                **{f"{a}_mm": _NUMBER for a in AXIS_NAMES},
                "k": _NUMBER,  # the coverage factor of the decision rule
                "uncorrected": {"type": "array", "items": {"enum": list(AXIS_NAMES)}},
                "assumed": {"type": "array", "items": {"type": "string"}},
                "components": {
                    "type": "object",
                    "properties": {k: _POSE3 for k in ("noise", "linearity", "geometry")},
                },
            },
        },
        {"type": "null"},
    ]
}
# true, false, "undecided" (the uncertainty cannot tell in from out), or null (no verdict).
VERDICT = {"anyOf": [{"type": ["boolean", "null"]}, {"const": "undecided"}]}


@dataclass(frozen=True)
class Channel:
    topic: str
    schema_name: str
    schema: dict[str, Any]


_FOXGLOVE_SCHEMAS = Path(__file__).with_name("foxglove_schemas")


@cache
def foxglove_schema(name: str) -> dict[str, Any]:
    """One of Foxglove's published JSON Schemas (`foxglove_schemas/NAME.json`, vendored)."""
    schema: dict[str, Any] = json.loads((_FOXGLOVE_SCHEMAS / f"{name}.json").read_text())
    return schema


def object_schema(title: str, properties: dict[str, Any], required: list[str]) -> dict[str, Any]:
    """The JSON Schema of one channel's messages: an object with these properties."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
    }


POINT = Channel(
    "/cts/point",
    "cts.PointDecision",
    object_schema(
        "One operator decision at one point",
        {
            "run": _TEXT,
            "index": _INT,
            "repeat": _INT,
            "point": _INT,
            "attempt": _INT,
            "decision": {"enum": ["accepted", "repeated", "skipped", "aborted"]},
            "mach": _NUMBER,
            "pressure_bar": _NUMBER,
            "theta_deg": _NUMBER,
            "commanded": _POSE_MOVERS,
            "measured": _NULLABLE_POSE,
            "error": _NULLABLE_POSE,
            "in_tolerance": VERDICT,  # the decision rule's (docs/runner.md, "The verdict")
            "uncertainty": _UNCERTAINTY,  # of `measured`; null when nothing was measured
            "note": _TEXT,  # only what the operator typed
            "operator": _TEXT,  # as named with --operator (else the login name), --yes too
            "mode": {"enum": ["interactive", "auto"]},  # auto: decided by --yes, not a person
            "reason": _TEXT,  # the cause: a skip's reason, why it aborted, what --yes decided
            # A `repeated` attempt the runner made again after a fault, a Ctrl-C or a
            # refused move (a retry), not the operator's repeat; absent in older logs.
            "retry": {"type": "boolean"},
            "move_s": _NUMBER,  # the attempt's motion on the driver's clock (cts.time_base)
            "wall_s": _NUMBER,  # the attempt on the host's clock, operator waits excluded
            "settle_s": _NUMBER,
        },
        [
            "run",
            "index",
            "attempt",
            "decision",
            "mach",
            "pressure_bar",
            "theta_deg",
            "commanded",
            "measured",
            "in_tolerance",
            "note",
        ],
    ),
)

SAMPLE = Channel(
    "/cts/samples",
    "cts.PotSample",
    object_schema(
        "Potentiometer sample of the three movers",
        {
            "run": _TEXT,
            "index": _INT,
            "attempt": _INT,
            "phase": {"enum": ["move", "settle", "idle"]},
            **{f"{a}_counts": _NUMBER for a in AXIS_NAMES},
            **{f"{a}_mm": _NUMBER for a in AXIS_NAMES},
        },
        [
            "run",
            "index",
            "attempt",
            "phase",
            *(f"{a}_counts" for a in AXIS_NAMES),
            *MOVER_FIELDS_MM,
        ],
    ),
)


@lru_cache(maxsize=256)
def _sample_prefix(run: str, index: int, attempt: int, phase: str) -> str:
    return (
        f'{{"run":{json.dumps(run)},"index":{int(index)},"attempt":{int(attempt)},'
        f'"phase":{json.dumps(phase)},'
    )


def encode_sample(
    run: str,
    index: int,
    attempt: int,
    phase: str,
    counts: tuple[int, int, int],
    mm: Movers3,
) -> bytes:
    """A /cts/samples message as JSON, written directly: the logger's hot path.

    Equal to json.dumps of the same fields (a test checks it); refuses
    non-finite millimetres, which JSON cannot carry.
    """
    if not all(math.isfinite(v) for v in mm):
        raise ValueError(f"non-finite potentiometer reading {mm}")
    c0, c1, c2 = (int(c) for c in counts)
    m0, m1, m2 = (float(v) for v in mm)
    tail = _SAMPLE_TAIL.format(c0, c1, c2, m0, m1, m2)
    return (_sample_prefix(run, index, attempt, phase) + tail).encode()


# The rest of a /cts/samples message: each mover's counts, then each one's millimetres.
_SAMPLE_TAIL = (
    ",".join(
        [*(f'"{a}_counts":{{}}' for a in AXIS_NAMES), *(f'"{a}_mm":{{!r}}' for a in AXIS_NAMES)]
    )
    + "}}"
)


def encode_pose(time_ns: int, x_mm: float, y_mm: float, alpha_deg: float) -> bytes:
    """A /cts/pose foxglove.FrameTransform as JSON, written directly (the hot path): frame
    `store` at P_M, in metres, turned about the model's z by -alpha (nose up for alpha > 0,
    as in cts_core.scene; campaign.log.foxglove_scene)."""
    from campaign.log.foxglove_scene import STORE_FRAME, encode_pose_frame

    return encode_pose_frame(time_ns, STORE_FRAME, x_mm, y_mm, alpha_deg)


COMMAND = Channel(
    "/cts/command",
    "cts.Command",
    object_schema(
        "One leg of the route as commanded, written when it ended",
        {
            "kind": _TEXT,
            "purpose": {
                "enum": [
                    "park",
                    "point",
                    "approach",
                    "overshoot",
                    "backoff",
                    "detour",
                    "theta-change",
                    "calibration",
                ]
            },
            "seq": _INT,
            "run": _TEXT,
            "index": _INT,
            "attempt": _INT,
            **{f"{a}_steps": _INT for a in AXIS_NAMES},
            **{f"from_{a}_steps": _INT for a in AXIS_NAMES},
            "planned_move_s": _NUMBER,
            "move_s": _NUMBER,
            "wall_s": _NUMBER,
            "outcome": {"enum": ["done", "interrupted"]},
        },
        ["kind"],
    ),
)

NAMED_NUMBERS = {"type": "object", "additionalProperties": _NUMBER}
_NULLABLE_INT = {"type": ["integer", "null"]}
STEP_RUN_FIELDS = {  # how a step of the tunnel's side ran (campaign.daq.step.StepOutcome)
    "ok": {"type": ["boolean", "null"]},
    "problem": _TEXT,
    "exit_code": _NULLABLE_INT,
    "connection_error": _TEXT,
    "duration_s": _NUMBER,
    "stderr_tail": _TEXT,
    "output_bytes": _INT,
    "output_head": _TEXT,
    "timed_out": {"type": "boolean"},
    "interrupted": {"type": "boolean"},
}

CONDITIONS = Channel(
    "/cts/conditions",
    "cts.TunnelConditions",
    object_schema(
        "Tunnel conditions: acknowledged by the operator for a run (kind absent or "
        "'acknowledged'), or read from the tunnel at a point (kind 'measured')",
        {
            "run": _TEXT,
            "mach": _NUMBER,
            "pressure_bar": _NUMBER,
            "theta_deg": _NUMBER,
            "operator": _TEXT,
            "kind": {"enum": ["acknowledged", "measured"]},
            "index": _INT,
            "attempt": _INT,
            "reading": _INT,
            "measured_mach": {"type": ["number", "null"]},
            "measured_pressure_bar": {"type": ["number", "null"]},
            "tolerance_mach": _NUMBER,
            "tolerance_pressure_bar": _NUMBER,
            "in_tolerance": {"type": ["boolean", "null"]},
            "values": NAMED_NUMBERS,
            "message": _TEXT,
            **STEP_RUN_FIELDS,
        },
        ["run", "mach", "pressure_bar", "theta_deg"],
    ),
)

ACQUISITION = Channel(
    "/cts/acquisition",
    "cts.Acquisition",
    object_schema(
        "One data acquisition of the tunnel's DAQ at a point: a durable 'started' record, "
        "then one 'done' record with the request, the reply and how the DAQ ran",
        {
            "phase": {"enum": ["started", "done"]},
            "run": _TEXT,
            "index": _INT,
            "repeat": _INT,
            "point": _INT,
            "attempt": _INT,
            "acquisition": _INT,  # 1-based, per point, across every log of the campaign
            "retry_of": _NULLABLE_INT,  # the acquisition this one runs again
            "resumed": {"type": "boolean"},  # it repeats one a killed session left undecided
            "when": {"enum": ["every-attempt", "accepted-only"]},
            "daq": _TEXT,  # the command line or HOST:PORT
            "request": {"type": "object"},
            "reply": {
                "anyOf": [
                    {
                        "type": "object",
                        "properties": {
                            "status": {"enum": ["ok", "error"]},
                            "values": NAMED_NUMBERS,
                            "files": {"type": "array", "items": _TEXT},
                            "message": _TEXT,
                        },
                    },
                    {"type": "null"},
                ]
            },
            "files": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "path": _TEXT,
                        "size": _NULLABLE_INT,
                        "sha256": _TEXT,
                        "error": _TEXT,
                        "attachment": _TEXT,
                    },
                },
            },
            # Each limit the matrix sets on a value (docs/acquisition.md): the value read
            # (null: not in the reply), its range, whether it stops the campaign, and ok.
            "limits": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "name": _TEXT,
                        "value": {"type": ["number", "null"]},
                        "min": {"type": ["number", "null"]},
                        "max": {"type": ["number", "null"]},
                        "stop": {"type": "boolean"},
                        "ok": {"type": "boolean"},
                    },
                },
            },
            **STEP_RUN_FIELDS,
        },
        ["phase", "run", "index", "attempt", "acquisition"],
    ),
)

_STATE = {  # the full-scale state of a trajectory (cts_core.trajectory.State.as_json)
    "type": "object",
    "properties": {
        k: _NUMBER for k in ("t_s", "x_m", "z_m", "theta_deg", "u_m_s", "w_m_s", "q_deg_s")
    },
    "required": ["t_s", "x_m", "z_m", "theta_deg", "u_m_s", "w_m_s", "q_deg_s"],
}
_FORCE = {
    "type": "object",
    "properties": {k: _NUMBER for k in ("fx_N", "fz_N", "m_Nm")},
    "required": ["fx_N", "fz_N", "m_Nm"],
}
_MODEL_POSE = {
    "type": "object",
    "properties": {k: _NUMBER for k in ("x_mm", "y_mm", "alpha_deg")},
    "required": ["x_mm", "y_mm", "alpha_deg"],
}

TRAJECTORY = Channel(
    "/cts/trajectory",
    "cts.TrajectoryStep",
    object_schema(
        "One rig pose of a captive trajectory (kind 'step': the loads measured there and the "
        "state they gave, written durably before the next move), or its end (kind 'end')",
        {
            "kind": {"enum": ["step", "end"]},
            "run": _TEXT,
            "index": _INT,  # the point the trajectory is flown from (its carriage pose)
            "attempt": _INT,
            "evaluation": _INT,  # 0-based: the rig pose's place in the trajectory
            "step": _INT,  # the integration step it belongs to
            "stage": _INT,  # its stage within the step (0: at the step's own state)
            "method": _TEXT,
            "dt_s": _NUMBER,
            "state": _STATE,  # where the loads were needed
            "incidence_deg": _NUMBER,
            "commanded": _POSE_MOVERS,
            "measured": _NULLABLE_POSE,
            "error": _NULLABLE_POSE,
            "in_tolerance": VERDICT,  # the pose's, by the decision rule, as a point's
            "uncertainty": _UNCERTAINTY,  # of `measured`, as a point's; null when none
            "tunnel": {
                "type": "object",
                "properties": {
                    "mach": _NUMBER,
                    "pressure_bar": _NUMBER,
                    "dynamic_pressure_pa": _NUMBER,
                    "source": {"enum": ["measured", "requested"]},
                },
            },
            "values": NAMED_NUMBERS,  # the acquire reply's values, as the DAQ gave them
            "loads": {  # in cts's convention, model scale, SI
                "type": "object",
                "properties": {
                    k: _NUMBER for k in ("normal_force_N", "axial_force_N", "pitching_moment_Nm")
                },
            },
            "coefficients": {
                "type": "object",
                "properties": {k: _NUMBER for k in ("cn", "ca", "cm")},
                "required": ["cn", "ca", "cm"],
            },
            "forces": {
                "type": "object",
                "properties": {
                    k: _FORCE for k in ("aerodynamic", "ejector", "gravity", "damping", "total")
                },
            },
            "derivative": {"type": "array", "items": _NUMBER},
            "completed": {"anyOf": [_STATE, {"type": "null"}]},  # the step it completed
            "next": {  # where the next loads are needed (null once it ends)
                "anyOf": [
                    {
                        "type": "object",
                        "properties": {
                            "evaluation": _INT,
                            "step": _INT,
                            "stage": _INT,
                            "state": _STATE,
                            "pose": _MODEL_POSE,
                        },
                    },
                    {"type": "null"},
                ]
            },
            "ended": _TEXT,  # the end condition this step met ("" when none)
            "reason": _TEXT,  # kind 'end': why the trajectory ended
            "evaluations": _INT,  # kind 'end': how many rig poses it took
            "last": {"anyOf": [_STATE, {"type": "null"}]},  # kind 'end': its last step
        },
        ["kind", "run", "index"],
    ),
)

EVENT = Channel(
    "/cts/event",
    "cts.Event",
    object_schema(
        "A campaign event: start, stop, fault, operator action",
        {"kind": _TEXT, "message": _TEXT, "level": {"enum": ["info", "warning", "error"]}},
        ["kind", "message", "level"],
    ),
)

FOXGLOVE_LOG = Channel("/foxglove/log", "foxglove.Log", foxglove_schema("Log"))

POSE_TRANSFORM = Channel(
    "/cts/pose", "foxglove.FrameTransform", foxglove_schema("FrameTransform")
)  # the measured pose: frame `store` (at most 10 Hz)
POSE_COMMANDED = Channel(
    "/cts/pose/commanded", "foxglove.FrameTransform", foxglove_schema("FrameTransform")
)  # where the leg under way goes: frame `store_commanded` (one per leg)
FRAME = Channel(
    "/cts/frame", "foxglove.FrameTransform", foxglove_schema("FrameTransform")
)  # world -> cts_model_frame: the pitch plane upright in Foxglove's z-up view
SCENE = Channel(
    "/cts/scene", "foxglove.SceneUpdate", foxglove_schema("SceneUpdate")
)  # walls, access hole, parent, store and sting (cts_core.scene)
MARKERS = Channel(
    "/cts/markers", "foxglove.SceneUpdate", foxglove_schema("SceneUpdate")
)  # one marker per point decision, coloured by its tolerance verdict

CALIBRATION_POINT = Channel(
    "/cts/calibration/point",
    "cts.CalibrationPoint",
    object_schema(
        "One settled position of a potentiometer calibration sweep",
        {
            "axis": {"enum": list(AXIS_NAMES)},
            "index": _INT,
            "direction": {"enum": [1, -1]},
            "steps": _INT,
            "position_mm": _NUMBER,
            "counts_mean": _NUMBER,
            "counts_std": _NUMBER,
            "samples": _INT,
        },
        [
            "axis",
            "index",
            "direction",
            "steps",
            "position_mm",
            "counts_mean",
            "counts_std",
            "samples",
        ],
    ),
)

CALIBRATION_FIT = Channel(
    "/cts/calibration/fit",
    "cts.CalibrationFit",
    object_schema(
        "One axis's fitted potentiometer calibration and backlash",
        {
            "axis": {"enum": list(AXIS_NAMES)},
            "counts_at_zero": _NUMBER,
            "counts_per_mm": _NUMBER,
            "backlash_mm": _NUMBER,
            "inl_max_mm": _NUMBER,
            "inl_rms_mm": _NUMBER,
            "noise_counts": _NUMBER,
            "previous_counts_at_zero": _NUMBER,
            "previous_counts_per_mm": _NUMBER,
            "previous_backlash_mm": _NUMBER,
            "clear_min_mm": _NUMBER,
            "clear_max_mm": _NUMBER,
            "accepted": {"type": "boolean"},
            "reason": _TEXT,
        },
        [
            "axis",
            "counts_at_zero",
            "counts_per_mm",
            "backlash_mm",
            "inl_max_mm",
            "inl_rms_mm",
            "noise_counts",
            "accepted",
        ],
    ),
)

CALIBRATION_CHANNELS = (CALIBRATION_POINT, CALIBRATION_FIT)

_POSE = {
    "type": "object",
    "properties": {k: _NUMBER for k in ("x_mm", "y_mm", "alpha_deg")},
    "required": ["x_mm", "y_mm", "alpha_deg"],
}
_MOVERS = {
    "type": "object",
    "properties": {f"{a}_mm": _NUMBER for a in AXIS_NAMES},
    "required": [f"{a}_mm" for a in AXIS_NAMES],
}

# The `instrument` step's (campaign.steps.instrument); here, as /cts/acquisition is, because
# `cts calibrate geometry` reads it too.
INSTRUMENT = Channel(
    "/cts/instrument",
    "cts.InstrumentReading",
    object_schema(
        "One reading of the external instrument at a settled point (the `instrument` step): "
        "the model pose in the instrument's own frame, with the movers as commanded",
        {
            "run": _TEXT,
            "index": _INT,
            "attempt": _INT,
            "reading": _INT,  # per attempt
            "theta_deg": _NUMBER,
            "movers": _MOVERS,  # as commanded: what `cts calibrate geometry` fits against
            # The potentiometers' reading there (null: not measured): the session's reference
            # offset between the step counts and the potentiometers, taken out of the fit.
            "measured_movers": {"anyOf": [_MOVERS, {"type": "null"}]},
            "pose": {"anyOf": [_POSE, {"type": "null"}]},  # null when no valid reading came
            "instrument": _TEXT,  # the command line or HOST:PORT
            "message": _TEXT,
            **STEP_RUN_FIELDS,
        },
        ["run", "index", "attempt", "reading", "theta_deg", "movers", "pose", "ok"],
    ),
)

SIM_TRUE_POSE = Channel(
    "/sim/true_pose",
    "sim.TruePose",
    object_schema(
        "SIMULATION ONLY (--sim-truth): where the simulated model really is, in the model "
        "frame; never written with a real driver",
        {
            "kind": {"enum": ["point", "sample"]},  # at a measured point, or a sample
            "run": _TEXT,
            "index": _INT,
            "attempt": _INT,
            "theta_deg": _NUMBER,
            **{k: _NUMBER for k in ("x_mm", "y_mm", "alpha_deg")},
        },
        ["kind", "run", "index", "attempt", "theta_deg", "x_mm", "y_mm", "alpha_deg"],
    ),
)

# The closing record of a session (MCAP metadata, written when it ends, fsynced):
# ended (completed, aborted), cause, and the counts accepted, skipped, repeated, not_done.
OUTCOME_METADATA = "cts.outcome"
# Every channel's id and topic (MCAP metadata, beside the header): the channel records are
# in the log's first chunk, and a reader still names the messages after damage to it.
CHANNELS_METADATA = "cts.channels"
# MCAP gives a metadata record no checksum: cts adds this key to each one it writes, the
# CRC-32 of the others (`metadata_crc`), and a reader drops a record that fails it.
METADATA_CRC_KEY = "crc32"


def metadata_crc(values: dict[str, str]) -> str:
    """The CRC-32 of a metadata record's keys and values (all but METADATA_CRC_KEY)."""
    import zlib

    items = sorted((k, v) for k, v in values.items() if k != METADATA_CRC_KEY)
    text = "".join(f"{k}\0{v}\0" for k, v in items)
    return f"{zlib.crc32(text.encode('utf-8', errors='surrogatepass')):08x}"


ALL_CHANNELS = (
    POINT,
    SAMPLE,
    COMMAND,
    CONDITIONS,
    ACQUISITION,
    TRAJECTORY,
    EVENT,
    FOXGLOVE_LOG,
    POSE_TRANSFORM,
    POSE_COMMANDED,
    FRAME,
    SCENE,
    MARKERS,
)

FOXGLOVE_LEVEL = {"info": 2, "warning": 3, "error": 4}
