"""The entry's time estimate: the moves, the settling, and the tunnel's own time.

One function, `estimate_time`, for everything that says how long is left: `cts validate`,
`cts plan`, and the runner's banner and countdown (with what is left of its route). The
tunnel's times come from the rig file (`tunnel.times`) or the matrix (`tunnel_times`):
`cts_core.rig.TunnelTimes`.

What is counted, in visiting order over the points still to visit:
- a *theta change* at each run whose sting tip differs from the run before (the
  first run's tip is mounted before the tunnel runs: not counted);
- a *Mach change* and a *pressure change* at each run whose Mach number or pressure
  differs from the run before, and both at the first run and after every theta change
  (the tunnel is brought to them from rest);
- an *acquisition* at each point with an `acquire` step (one per point: a repeat or
  a retry comes on top, as operator time does);
- every leg's move time and every point's settle time;
- a captive trajectory's point counts a settle and an acquisition for each rig pose
  its time limit allows (`Trajectory.evaluations`: the most it can take, so an upper
  bound); the moves between its poses are not known before they are flown.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from campaign.output import duration
from campaign.planning.route import Leg
from cts_core.rig import TunnelTimes
from schemas.expand import MatrixPoint, PointKey


@dataclass(frozen=True)
class Estimate:
    """How long what is left takes (seconds, on the rig's and the tunnel's clock)."""

    move_s: float
    settle_s: float
    mach_changes: int
    pressure_changes: int
    theta_changes: int
    acquisitions: int
    times: TunnelTimes

    @property
    def mach_changes_s(self) -> float:
        return self.mach_changes * self.times.mach_change_s

    @property
    def pressure_changes_s(self) -> float:
        return self.pressure_changes * self.times.pressure_change_s

    @property
    def theta_changes_s(self) -> float:
        return self.theta_changes * self.times.theta_change_s

    @property
    def acquisitions_s(self) -> float:
        return self.acquisitions * self.times.acquisition_s

    @property
    def tunnel_s(self) -> float:
        """The tunnel's share: its changes of conditions and sting tip, the acquisitions."""
        return (
            self.mach_changes_s + self.pressure_changes_s + self.theta_changes_s
        ) + self.acquisitions_s

    @property
    def positioning_s(self) -> float:
        """The CTS's share: every move and every settle."""
        return self.move_s + self.settle_s

    @property
    def total_s(self) -> float:
        return self.positioning_s + self.tunnel_s

    def rig_parts(self) -> str:
        """The rig's share, for a person: `1 min 51 s moving, 2.0 s settling` (rig time)."""
        return f"{duration(self.move_s)} moving, {duration(self.settle_s)} settling"

    def tunnel_parts(self) -> str:
        """The tunnel's share, for a person: `1 Mach change (2 min 00 s), ...`; "" if none."""
        words = []
        for count, noun, seconds in (
            (self.mach_changes, "Mach change", self.mach_changes_s),
            (self.pressure_changes, "pressure change", self.pressure_changes_s),
            (self.theta_changes, "sting change", self.theta_changes_s),
            (self.acquisitions, "acquisition", self.acquisitions_s),
        ):
            if count:
                plural = noun if count == 1 else f"{noun}s"
                words.append(f"{count} {plural} ({duration(seconds)})")
        return ", ".join(words)

    def parts(self) -> str:
        """Where the time goes, for a person: `1 min 51 s moving, 2.0 s settling, ...`."""
        return ", ".join(w for w in (self.rig_parts(), self.tunnel_parts()) if w)

    def as_json(self) -> dict[str, float | int]:
        return {
            "move_s": self.move_s,
            "settle_s": self.settle_s,
            "mach_changes": self.mach_changes,
            "mach_changes_s": self.mach_changes_s,
            "pressure_changes": self.pressure_changes,
            "pressure_changes_s": self.pressure_changes_s,
            "theta_changes": self.theta_changes,
            "theta_changes_s": self.theta_changes_s,
            "acquisitions": self.acquisitions,
            "acquisitions_s": self.acquisitions_s,
            "tunnel_s": self.tunnel_s,
            "total_s": self.total_s,
        }


def estimate_time(
    legs: Iterable[Leg],
    points: Sequence[MatrixPoint],
    times: TunnelTimes,
    conditions_of: MatrixPoint | None = None,
    flown: Mapping[PointKey, int] | None = None,
) -> Estimate:
    """The time of `legs` (the route still to move) and `points` (the points still to
    visit, in visiting order) with the tunnel's `times`.

    `conditions_of` is a point of the run whose conditions the tunnel holds now (its
    Mach number, pressure and sting tip); None when the tunnel is not yet set (the
    start of an entry): then the first run's conditions count as changes. `flown`: the
    rig poses a resumed trajectory's point already flew (its logs'), not counted again.
    """
    mach = pressure = theta = acquisitions = 0
    settle_s = 0.0
    before = conditions_of
    for p in points:
        if before is None:  # the tunnel is brought to the first run's conditions
            mach, pressure = mach + 1, pressure + 1
        elif p.run != before.run:
            tip_changed = p.theta_deg != before.theta_deg  # then from rest again
            theta += int(tip_changed)
            mach += int(tip_changed or p.mach != before.mach)
            pressure += int(tip_changed or p.pressure_bar != before.pressure_bar)
        poses = 1
        if p.trajectory is not None:
            poses = max(1, p.trajectory.evaluations - (flown or {}).get(p.key, 0))
        acquisitions += poses * int(p.steps.acquire is not None)
        settle_s += poses * p.settle_s
        before = p
    return Estimate(
        move_s=float(sum(leg.move_s for leg in legs)),
        settle_s=settle_s,
        mach_changes=mach,
        pressure_changes=pressure,
        theta_changes=theta,
        acquisitions=acquisitions,
        times=times,
    )
