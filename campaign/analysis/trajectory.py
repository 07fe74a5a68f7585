"""Captive trajectories in the logs: every rig pose, the trajectory's states, the prediction.

`/cts/trajectory` holds one `step` record per rig pose (the state where the
loads were needed, the pose commanded and measured, the loads, coefficients and
forces, the step it completed) and one `end` record. A trajectory resumed
after a crash spans several logs: its records are read in campaign order.
The states of the trajectory are the release state and every completed step.
When the run matrix names an offline prediction, it is interpolated at the
flown times and the differences are given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from campaign.log import TRAJECTORY, RawLog
from campaign.planning import Plan
from schemas.trajectory_setup import Trajectory

STATE = ("t_s", "x_m", "z_m", "theta_deg", "u_m_s", "w_m_s", "q_deg_s")
POSE = ("x_mm", "y_mm", "alpha_deg", "dx_mm", "dyf_mm", "dym_mm")
ORIGINS = ("aerodynamic", "ejector", "gravity", "damping", "total")
FORCE = ("fx_N", "fz_N", "m_Nm")
LOADS = ("normal_force_N", "axial_force_N", "pitching_moment_Nm")
COMPARED = (("x_m", "x_m"), ("z_m", "z_m"), ("theta_deg", "theta_deg"))


@dataclass
class Flown:
    """One trajectory as the logs hold it.

    steps: one row per rig pose (`evaluation`), with the session it was flown in.
    states: the trajectory itself, one row per completed step from the release,
        with the model pose of that step where the rig measured it (stage 0), and,
        with a prediction, the predicted x, z, theta and the differences.
    """

    run: str
    index: int
    steps: pd.DataFrame
    states: pd.DataFrame
    ended: str  # why it ended; "" when the logs hold no end (interrupted)
    trajectory: Trajectory | None  # from the rebuilt plan, when it could be rebuilt

    @property
    def sessions(self) -> int:
        return int(self.steps["session"].nunique()) if len(self.steps) else 0


def _flat_step(record: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "evaluation": int(record["evaluation"]),
        "step": int(record["step"]),
        "stage": int(record["stage"]),
        **{k: float(record["state"][k]) for k in STATE},
        "incidence_deg": float(record["incidence_deg"]),
    }
    for kind in ("commanded", "measured", "error"):
        pose = record.get(kind) or {}
        for k in POSE:
            value = pose.get(k)
            row[f"{kind}_{k}"] = math.nan if value is None else float(value)
    # The measured pose's standard uncertainty and its verdict, as a point's (NaN and ""
    # in logs from before issue 21, and where nothing was measured).
    stated = record.get("uncertainty") or {}
    for k in ("x_mm", "y_mm", "alpha_deg", "position_mm"):
        value = stated.get(k)
        row[f"uncertainty_{k}"] = math.nan if value is None else float(value)
    verdict = record.get("in_tolerance")
    row["in_tolerance"] = "in" if verdict is True else "out" if verdict is False else verdict or ""
    tunnel = record.get("tunnel") or {}
    row["tunnel_mach"] = tunnel.get("mach", math.nan)
    row["tunnel_pressure_bar"] = tunnel.get("pressure_bar", math.nan)
    row["tunnel_q_pa"] = tunnel.get("dynamic_pressure_pa", math.nan)
    row["tunnel_source"] = tunnel.get("source", "")
    row.update({k: float(record["loads"][k]) for k in LOADS})
    row.update({k: float(record["coefficients"][k]) for k in ("cn", "ca", "cm")})
    for origin in ORIGINS:
        row.update({f"{origin}_{k}": float(record["forces"][origin][k]) for k in FORCE})
    row["completed"] = record.get("completed") is not None
    row["ended"] = record.get("ended", "")
    for name, value in (record.get("values") or {}).items():
        row[f"value_{name}"] = value
    return row


def _states(records: list[dict[str, Any]], steps: pd.DataFrame) -> pd.DataFrame:
    """The release state and each completed step, with its stage-0 rig pose if measured."""
    if not records:
        return pd.DataFrame(columns=["step", *STATE])
    rows = [{"step": 0, **{k: float(records[0]["state"][k]) for k in STATE}}]
    for r in records:
        done = r.get("completed")
        if done is not None:
            rows.append({"step": int(r["step"]) + 1, **{k: float(done[k]) for k in STATE}})
    states = pd.DataFrame(rows)
    at_step = steps[steps["stage"] == 0]
    pose = [
        f"{kind}_{k}" for kind in ("commanded", "measured") for k in ("x_mm", "y_mm", "alpha_deg")
    ]
    return states.merge(at_step[["step", *pose]], on="step", how="left")


def _compare(states: pd.DataFrame, trajectory: Trajectory | None) -> pd.DataFrame:
    """The prediction at the flown times (where it covers them) and flown - predicted."""
    if trajectory is None or not trajectory.prediction or not len(states):
        return states
    p = trajectory.prediction
    t = np.array([r.t_s for r in p])
    inside = (states["t_s"] >= t[0] - 1e-12) & (states["t_s"] <= t[-1] + 1e-12)
    out = states.copy()
    for column, name in COMPARED:
        predicted = np.interp(states["t_s"], t, np.array([getattr(r, name) for r in p]))
        out[f"predicted_{column}"] = np.where(inside, predicted, np.nan)
        out[f"difference_{column}"] = out[column] - out[f"predicted_{column}"]
    return out


def _trajectories_of(plan: Plan | None) -> dict[tuple[str, int], Trajectory]:
    if plan is None:
        return {}
    return {
        (p.point.run, p.point.index): p.point.trajectory
        for p in plan.points
        if p.point.trajectory is not None
    }


def flown_trajectories(raws: list[RawLog], plan: Plan | None) -> list[Flown]:
    """Every trajectory of the logs (given in campaign order), in the order first flown."""
    records: dict[tuple[str, int], list[tuple[int, int, dict[str, Any]]]] = {}
    ends: dict[tuple[str, int], str] = {}
    for session, raw in enumerate(raws):
        for (time_ns, _), record in zip(
            raw.messages.get(TRAJECTORY.topic, []), raw.decode(TRAJECTORY.topic), strict=True
        ):
            key = (str(record["run"]), int(record["index"]))
            if record["kind"] == "end":
                ends[key] = str(record["reason"])
            else:
                records.setdefault(key, []).append((session, time_ns, record))
    known = _trajectories_of(plan)
    flown = []
    for key in dict.fromkeys([*records, *ends]):
        rows = []
        kept: dict[int, dict[str, Any]] = {}
        for session, time_ns, record in records.get(key, []):
            rows.append({"session": session, "log_time_ns": time_ns, **_flat_step(record)})
            kept[int(record["evaluation"])] = record
        steps = pd.DataFrame(rows)
        if len(steps):
            # A pose logged twice (never, by the runner) counts once: its last record.
            steps = steps.drop_duplicates("evaluation", keep="last").sort_values("evaluation")
            steps = steps.reset_index(drop=True)
        ordered = [kept[e] for e in sorted(kept)]
        states = _compare(_states(ordered, steps), known.get(key))
        flown.append(Flown(key[0], key[1], steps, states, ends.get(key, ""), known.get(key)))
    return flown


def _max_abs(values: pd.Series) -> float | None:
    v = values.dropna().abs()
    return float(v.max()) if len(v) else None


def _rms(values: pd.Series) -> float | None:
    v = values.dropna().to_numpy(dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else None


def trajectory_summary(flown: Flown) -> dict[str, Any]:
    """The numbers `summary.json` and the tables give of one trajectory."""
    steps, states = flown.steps, flown.states
    last = states.iloc[-1] if len(states) else None
    position = pd.Series(
        np.hypot(steps["error_x_mm"], steps["error_y_mm"]) if len(steps) else [], dtype=float
    )
    doc: dict[str, Any] = {
        "run": flown.run,
        "index": flown.index,
        "ended": flown.ended,
        "rig_poses": len(steps),
        "steps": int(states["step"].max()) if len(states) else 0,
        "sessions": flown.sessions,
        "method": None if flown.trajectory is None else flown.trajectory.method.name,
        "dt_s": None if flown.trajectory is None else flown.trajectory.dt_s,
        "last": None if last is None else {k: float(last[k]) for k in STATE},
        "max_position_error_mm": _max_abs(position),
        "rms_position_error_mm": _rms(position),
        "max_alpha_error_deg": _max_abs(steps["error_alpha_deg"]) if len(steps) else None,
        # The largest standard uncertainty stated of a rig pose's measured position, and the
        # poses whose verdict was not "in" (None and 0 in logs without it).
        "max_position_uncertainty_mm": _max_abs(steps["uncertainty_position_mm"])
        if len(steps)
        else None,
        "poses_not_in_tolerance": int((steps["in_tolerance"].isin(["out", "undecided"])).sum())
        if len(steps)
        else 0,
        "prediction": None,
    }
    if "predicted_x_m" in states:
        compared = states.dropna(subset=["predicted_x_m"])
        doc["prediction"] = {
            "compared_steps": len(compared),
            "until_t_s": float(compared["t_s"].max()) if len(compared) else None,
            **{f"max_difference_{c}": _max_abs(compared[f"difference_{c}"]) for c, _ in COMPARED},
        }
    return doc
