"""The one live line an operator watches during every motion: which leg, toward which
point, where the model is, where the point is, how far and how long to go.

The pose is the forward kinematics of the potentiometers (what the rig really
did), not of the step counts (what it was told), so a mover that slips shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from campaign.output import duration, estimate
from campaign.runner.measurement import measured_of
from cts_core.kinematics import Movers3
from cts_core.rig import Rig

if TYPE_CHECKING:
    from campaign.planning import Estimate
    from drivers.status import TimeBase


@dataclass(frozen=True)
class Motion:
    """One motion as the operator sees it: a leg of the route, a jog, a settle."""

    what: str  # the leg's purpose ("approach", "point", "park"...), "jog" or "settle"
    target_mm: Movers3 | None  # where it ends (its step counts); None while settling
    theta_deg: float  # the sting tip mounted, for the pose
    planned_s: float  # how long it should take on the rig's clock
    toward: str = ""  # the point it serves ("R1 point 2"); "" for park legs and jogs
    # The point's own targets: shown, rather than the motors' backlash overshoot.
    point_mm: Movers3 | None = None


def without_tunnel(time_base: TimeBase | None) -> bool:
    """True on the in-process simulator (its own clock): no tunnel runs beside it, so
    the tunnel's times (a Mach change's minutes) are never waited for there."""
    return time_base is not None and time_base.source == "rig"


def time_left(left: Estimate, time_base: TimeBase | None, then: str = "") -> str:
    """What is still to come, on the one clock on the screen (`campaign.output.estimate`):
    the rig's moves and settles, and the tunnel's times where a tunnel runs."""
    tunnel_s = 0.0 if without_tunnel(time_base) else left.tunnel_s
    return estimate(left.positioning_s, time_base, tunnel_s, then)


def time_to_go(left: Estimate, time_base: TimeBase) -> str:
    """The banner's time to go and where it goes. On the rig's own scaled clock the rig's
    parts are named as its; on the simulator the tunnel's times are named apart, since
    nothing there waits for them (a demo at 20x finishes in seconds, not minutes)."""
    text = time_left(left, time_base, " to go")
    scaled = time_base.rig_per_wall != 1.0 and not math.isinf(time_base.rig_per_wall)
    rig = f"on the rig's clock {left.rig_parts()}" if scaled else left.rig_parts()
    if not left.tunnel_s:
        return f"{text} ({rig})"
    if not without_tunnel(time_base):
        return f"{text} ({rig}, {left.tunnel_parts()})"
    return (
        f"{text} ({rig}); a tunnel adds {duration(left.tunnel_s)} "
        f"({left.tunnel_parts()}), which the simulator does not wait for"
    )


def pose_text(rig: Rig, movers_mm: Movers3, theta_deg: float) -> str:
    """`x 10.000 y -5.000 mm alpha 0.000 deg`, or why there is no pose."""
    pose = measured_of(rig, movers_mm, theta_deg)
    if pose is None:
        return "no pose (the movers are outside what the support can span)"
    return f"x {pose.x_mm:.3f} y {pose.y_mm:.3f} mm alpha {pose.alpha_deg:.3f} deg"


def progress_line(
    rig: Rig,
    motion: Motion,
    pot_mm: Movers3,
    elapsed_s: float,
    time_base: TimeBase | None = None,
) -> str:
    """One line: the leg and the point it serves, the measured pose, the point's pose,
    the distance and the time to go (on the clock `campaign.output.estimate` names)."""
    left = estimate(max(motion.planned_s - elapsed_s, 0.0), time_base, then=" left")
    now = pose_text(rig, pot_mm, motion.theta_deg)
    if motion.target_mm is None:
        where = f" at {motion.toward}" if motion.toward else ""
        return f"  {motion.what}{where}: {now}; {left}"
    name = f"{motion.what} leg to {motion.toward}" if motion.toward else motion.what
    shown = motion.point_mm or motion.target_mm
    # Onto the point, the distance to the point itself; on the way, to the leg's end.
    to_go_mm = math.dist(pot_mm, shown if motion.what == "point" else motion.target_mm)
    target = pose_text(rig, shown, motion.theta_deg)
    return f"  {name}: {now} -> {target}; {to_go_mm:.2f} mm to go, {left}"
