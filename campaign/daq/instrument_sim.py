"""A simulated external instrument (`cts instrument-sim`): the simulator's truth, with noise,
in a frame of its own (docs/calibration.md).

It answers the `instrument` step's request (docs/acquisition.md) from the request's
`sim_true_pose`, which `cts run --sim-truth` adds (SIMULATION ONLY): where the model
really is, in the model frame. It turns it into its own frame, instrument =
R(rotation) model + (x, y) and alpha + rotation, and adds normal noise, seeded by the
point and the reading so that a session can be run again to the same readings.
Without `sim_true_pose` (a real rig, or no `--sim-truth`) it refuses to make a pose up.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from cts_core.calibration import to_frame


@dataclass(frozen=True)
class InstrumentFrame:
    """Where the simulated instrument stands, and how well it reads."""

    x_mm: float = 0.0  # the model frame's origin in the instrument's frame
    y_mm: float = 0.0
    rotation_deg: float = 0.0  # the instrument's axes turned by this from the model's
    noise_mm: float = 0.02  # one reading's sigma, x and y
    noise_deg: float = 0.005  # one reading's sigma, alpha
    seed: int = 0


class NoTruth(ValueError):
    """The request holds no `sim_true_pose`: there is nothing to read."""


def _rng(frame: InstrumentFrame, request: dict[str, Any]) -> np.random.Generator:
    key = [request.get(k) for k in ("run", "index", "attempt", "reading", "campaign")]
    digest = hashlib.sha256(json.dumps([frame.seed, *key], default=str).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def instrument_reply(request: dict[str, Any], frame: InstrumentFrame) -> dict[str, Any]:
    """The reply to one `instrument` request; raises NoTruth without `sim_true_pose`."""
    truth = request.get("sim_true_pose")
    if not isinstance(truth, dict):
        raise NoTruth(
            "no sim_true_pose in the request: the simulated instrument reads the simulator's "
            "truth, which cts run gives only with --sim-truth"
        )
    pose = np.array([[float(truth["x_mm"]), float(truth["y_mm"]), float(truth["alpha_deg"])]])
    seen = to_frame(np.array([frame.x_mm, frame.y_mm, frame.rotation_deg]), pose)[0]
    noise = _rng(frame, request).normal(0.0, 1.0, 3)
    seen = seen + noise * np.array([frame.noise_mm, frame.noise_mm, frame.noise_deg])
    x, y, alpha = (round(float(v), 6) for v in seen)
    return {
        "status": "ok",
        "values": {"x_mm": x, "y_mm": y, "alpha_deg": alpha},
        "message": "simulated instrument (the simulator's truth, in its own frame)",
    }


def read_mark(
    frame: InstrumentFrame, mark_mm: tuple[float, float], samples: int = 1
) -> tuple[float, float]:
    """The instrument's reading of a reference mark at `mark_mm` in the model frame: in its
    own frame, the mean of `samples` readings with its noise (seeded by the mark)."""
    where = np.array([frame.x_mm, frame.y_mm, frame.rotation_deg])
    seen = to_frame(where, np.array([[*mark_mm, 0.0]]))
    key = json.dumps([frame.seed, "mark", *(float(v) for v in mark_mm)]).encode()
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(key).digest()[:8], "little"))
    noise = rng.normal(0.0, frame.noise_mm, (max(samples, 1), 2)).mean(axis=0)
    return float(seen[0, 0] + noise[0]), float(seen[0, 1] + noise[1])
