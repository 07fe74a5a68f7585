"""The one live line an operator watches during every motion: where the model is, where
it is going, how far and how long to go.

The pose is the forward kinematics of the potentiometers (what the rig really
did), not of the step counts (what it was told), so a mover that slips shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from campaign.output import duration
from campaign.runner.measurement import measured_of
from cts_core.kinematics import Movers3
from cts_core.rig import Rig


@dataclass(frozen=True)
class Motion:
    """One motion as the operator sees it: a leg of the route, a jog, a settle."""

    what: str  # the leg's purpose ("approach", "point", "park"...), "jog" or "settle"
    target_mm: Movers3 | None  # None while settling: nothing is going anywhere
    theta_deg: float  # the sting tip mounted, for the pose
    planned_s: float  # how long it should take on the rig's clock


def pose_text(rig: Rig, movers_mm: Movers3, theta_deg: float) -> str:
    """`x 10.000 y -5.000 mm alpha 0.000 deg`, or why there is no pose."""
    pose = measured_of(rig, movers_mm, theta_deg)
    if pose is None:
        return "no pose (the movers are outside what the support can span)"
    return f"x {pose.x_mm:.3f} y {pose.y_mm:.3f} mm alpha {pose.alpha_deg:.3f} deg"


def progress_line(rig: Rig, motion: Motion, pot_mm: Movers3, elapsed_s: float) -> str:
    """One line: the measured pose, the target pose, the distance and the time to go."""
    left = duration(max(motion.planned_s - elapsed_s, 0.0))
    now = pose_text(rig, pot_mm, motion.theta_deg)
    if motion.target_mm is None:
        return f"  {motion.what}: {now}; {left} left"
    to_go_mm = math.dist(pot_mm, motion.target_mm)
    target = pose_text(rig, motion.target_mm, motion.theta_deg)
    return f"  {motion.what}: {now} -> {target}; {to_go_mm:.2f} mm to go, {left} left"
