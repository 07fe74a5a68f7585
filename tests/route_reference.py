"""An independent statement of the route's rules, written from docs/runner.md, not from the code.

From park, through the points in visiting order, every mover ends each point moving in
the approach direction: a mover whose target lies behind its carriage first goes to a
waypoint half a millimetre short of the target (the approach leg); the last leg puts the
nut half the backlash past the target, inside the stroke. A mover whose target is within
half a millimetre of its stroke's end on the approach side (no room for the waypoint)
approaches it from the other side, for that point only. A change of sting tip angle goes through park at
the old angle; the route ends at park. Times are the synchronised trapezoid of each leg's
whole-step distances.
"""

from __future__ import annotations

import numpy as np

from cts_core.motion import sync_profile

OVERSHOOT_MM = 0.5


def expected_legs(rig, points, direction=1):
    """[(purpose, (run, index) or None, end_steps, move_s)] for points given as dicts with
    run, index, theta_deg and dx_mm, dyf_mm, dym_mm (the plan's ok points, in order)."""
    spm = np.array([a.steps_per_mm for a in rig.axes])
    half = np.array([a.backlash_mm / 2 for a in rig.axes])
    low = np.array([a.stroke_mm.min for a in rig.axes])
    high = np.array([a.stroke_mm.max for a in rig.axes])
    v = [a.max_speed_mm_s for a in rig.axes]
    acc = [a.max_accel_mm_s2 for a in rig.axes]
    park = np.rint(np.array(rig.park_mm) * spm).astype(int)
    nut, carriage, theta = park, park / spm, None
    legs = []

    def go(purpose, key, end):
        nonlocal nut
        if purpose in ("park", "theta-change") and tuple(end) == tuple(nut):
            return
        t = sync_profile((end - nut) / spm, v, acc).duration_s
        legs.append((purpose, key, tuple(int(e) for e in end), t))
        nut = end

    for p in points:
        if theta is not None and p["theta_deg"] != theta:
            go("theta-change", None, park)
            carriage = park / spm
        theta = p["theta_deg"]
        target = np.array([p["dx_mm"], p["dyf_mm"], p["dym_mm"]])
        key = (p["run"], p["index"])
        side = np.full(3, direction)
        for i in range(3):
            short, past = target[i] - direction * OVERSHOOT_MM, target[i] + direction * OVERSHOOT_MM
            if direction and not low[i] <= short <= high[i] and low[i] <= past <= high[i]:
                side[i] = -direction
        if direction:
            behind = (target - carriage) * side < -1e-6
            if behind.any():
                via = np.where(behind, target - side * OVERSHOOT_MM, target)
                go("approach", key, np.rint(via * spm).astype(int))
        nut_target = np.clip(target + side * half, low, high)
        go("point", key, np.rint(nut_target * spm).astype(int))
        carriage = target
    if theta is not None:
        go("park", None, park)
    return legs


def plan_legs(plan_json):
    """The plan JSON's legs in route order: [(purpose, key or None, end_steps, move_s)]."""
    legs = []
    for p in plan_json["points"]:
        for leg in p.get("legs", []):
            legs.append((leg["seq"], leg["purpose"], (p["run"], p["index"]), leg))
    for leg in plan_json["legs"]:
        legs.append((leg["seq"], leg["purpose"], None, leg))
    legs.sort(key=lambda item: item[0])
    return [
        (purpose, key, (leg["dx_steps"], leg["dyf_steps"], leg["dym_steps"]), leg["move_s"])
        for _, purpose, key, leg in legs
    ]
