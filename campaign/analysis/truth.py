"""The measurement judged: its stated uncertainty, and, for a simulation, the truth.

Every `/cts/point` carries the standard uncertainty of its measured pose and a
verdict by a stated rule (in, out, or undecided: docs/runner.md). A log made
under `--sim-truth` also holds `/sim/true_pose` (simulation only): where the
model really was at each measured point. From it the analysis adds, beside the
measured error (measured - commanded), the truth error (true - commanded: how
far the model really was from where it was asked to be) and the measurement's
own error (measured - true: how far the log's `measured` is from the truth),
and how many verdicts agree with the truth's at the point's tolerance (an
`undecided` verdict counts as a disagreement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from campaign.analysis.frames import to_frame
from campaign.log import SIM_TRUE_POSE, RawLog

POSE = ("x_mm", "y_mm", "alpha_deg")
KEY = ["session", "run", "index", "attempt"]


def true_points(raws: list[RawLog]) -> pd.DataFrame:
    """Where the model really was at each measured attempt (empty without a truth)."""
    frames = []
    for session, raw in enumerate(raws):
        frame = to_frame(SIM_TRUE_POSE, raw.messages.get(SIM_TRUE_POSE.topic, []))
        frame = frame[frame["kind"] == "point"].assign(session=session)
        frames.append(frame.groupby(KEY, sort=False).tail(1))  # the last settle of an attempt
    columns = [*KEY, *POSE]
    if not frames:
        return pd.DataFrame(columns=columns)
    table = pd.concat(frames, ignore_index=True)[columns]
    return table.rename(columns={q: f"true_{q}" for q in POSE})


def join_truth(points: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """The points with true_*, truth_error_* (true - commanded) and measurement_error_*
    (measured - true) columns, when the logs have the truth; unchanged otherwise."""
    if not len(truth):
        return points
    joined = points.merge(truth, on=KEY, how="left", validate="many_to_one")
    for q in POSE:
        joined[f"truth_error_{q}"] = joined[f"true_{q}"] - joined[f"commanded_{q}"]
        joined[f"measurement_error_{q}"] = joined[f"measured_{q}"] - joined[f"true_{q}"]
    for kind in ("truth_error", "measurement_error"):
        joined[f"{kind}_position_mm"] = np.hypot(joined[f"{kind}_x_mm"], joined[f"{kind}_y_mm"])
    return joined


def uncorrected_axes(raws: list[RawLog]) -> list[str]:
    """Per /cts/point message, in the points frame's order: the potentiometers its
    uncertainty names as read outside their linearity table ("dyf,dym"; "" for none)."""
    from campaign.log import POINT

    out = []
    for raw in raws:
        for point in raw.decode(POINT.topic):
            u = point.get("uncertainty") or {}
            out.append(",".join(u.get("uncorrected") or []))
    return out


def verdict_of(value: object) -> str:
    """A logged in_tolerance as "in", "out", "undecided" or "none"."""
    if value is True:
        return "in"
    if value is False:
        return "out"
    return "undecided" if value == "undecided" else "none"


@dataclass(frozen=True)
class UncertaintyStats:
    """The stated standard uncertainty of the final measurements, and their verdicts."""

    n: int  # final measurements with an uncertainty
    position_rms_mm: float
    position_max_mm: float
    alpha_rms_deg: float
    alpha_max_deg: float
    verdict_in: int
    verdict_out: int
    verdict_undecided: int
    uncorrected: int  # with a potentiometer outside its linearity table
    assumed: str  # what the rig file's calibration left ASSUMED ("" when all measured)


@dataclass(frozen=True)
class TruthStats:
    """The final measurements against the simulator's truth."""

    n: int
    truth_position_rms_mm: float  # true - commanded
    truth_position_max_mm: float
    truth_alpha_rms_deg: float
    truth_alpha_max_deg: float
    measurement_position_rms_mm: float  # measured - true
    measurement_position_max_mm: float
    measurement_alpha_rms_deg: float
    measurement_alpha_max_deg: float
    verdicts_compared: int  # final measurements with a tolerance and a truth
    verdicts_agreeing: int  # the logged verdict equal to the truth's (undecided never is)


def _rms_max(values: pd.Series) -> tuple[float, float]:
    v = values.to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(v * v))), float(np.max(np.abs(v)))


def uncertainty_stats(final: pd.DataFrame, assumed: str) -> UncertaintyStats | None:
    if "uncertainty_position_mm" not in final or final["uncertainty_position_mm"].isna().all():
        return None
    stated = final[final["uncertainty_position_mm"].notna()]
    verdicts = stated["in_tolerance"].map(verdict_of)
    pos = _rms_max(stated["uncertainty_position_mm"])
    alpha = _rms_max(stated["uncertainty_alpha_deg"])
    uncorrected = int(stated["uncorrected_axes"].fillna("").astype(bool).sum())
    return UncertaintyStats(
        n=len(stated),
        position_rms_mm=pos[0],
        position_max_mm=pos[1],
        alpha_rms_deg=alpha[0],
        alpha_max_deg=alpha[1],
        verdict_in=int((verdicts == "in").sum()),
        verdict_out=int((verdicts == "out").sum()),
        verdict_undecided=int((verdicts == "undecided").sum()),
        uncorrected=uncorrected,
        assumed=assumed,
    )


def truth_stats(final: pd.DataFrame) -> TruthStats | None:
    if "true_x_mm" not in final or final["true_x_mm"].isna().all():
        return None
    f = final[final["true_x_mm"].notna()]
    t_pos, t_alpha = _rms_max(f["truth_error_position_mm"]), _rms_max(f["truth_error_alpha_deg"])
    m_pos = _rms_max(f["measurement_error_position_mm"])
    m_alpha = _rms_max(f["measurement_error_alpha_deg"])
    compared = agreeing = 0
    if "tolerance_position_mm" in f and f["tolerance_position_mm"].notna().all():
        truly_in = (f["truth_error_position_mm"] <= f["tolerance_position_mm"]) & (
            f["truth_error_alpha_deg"].abs() <= f["tolerance_alpha_deg"]
        )
        logged = f["in_tolerance"].map(verdict_of)
        compared = len(f)
        agreeing = int(((logged == "in") & truly_in).sum() + ((logged == "out") & ~truly_in).sum())
    return TruthStats(
        n=len(f),
        truth_position_rms_mm=t_pos[0],
        truth_position_max_mm=t_pos[1],
        truth_alpha_rms_deg=t_alpha[0],
        truth_alpha_max_deg=t_alpha[1],
        measurement_position_rms_mm=m_pos[0],
        measurement_position_max_mm=m_pos[1],
        measurement_alpha_rms_deg=m_alpha[0],
        measurement_alpha_max_deg=m_alpha[1],
        verdicts_compared=compared,
        verdicts_agreeing=agreeing,
    )
