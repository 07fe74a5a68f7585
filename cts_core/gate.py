"""The one gate every commanded move passes: nothing moves along an unchecked path.

A move is the straight line in mover space from where the step counts are to
the commanded step counts (cts_core.motion). It is allowed only when both ends
are inside the workspace (which is convex in mover space, so the whole line
is) and the collision envelope proves the whole path clear by the rig's margin
(cts_core.paths: sampling with a proven bound, docs/collision.md).

The planner's route (campaign.planning.route) asks the gate about every leg
before it says yes, and the runner asks again, from the real step counts,
before it sends each leg. Both ask the same `MoveGate`, so a leg the route
checked is answered from the gate's memory and the runtime check is the same
decision, never a different one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clearance import pose_clearance
from .errors import CtsCoreError
from .kinematics import Movers3
from .limits import check_movers
from .paths import PATH_UNSAFE, UNPROVEN, path_clearance
from .rig import Rig
from .scene import scene_for
from .steps import step_rows_to_movers

Steps3 = tuple[int, int, int]
MoveKey = tuple[Steps3, Steps3, float]  # start steps, end steps, theta_deg


@dataclass(frozen=True)
class MoveCheck:
    """The verdict on one move: `min_clearance_mm` is None where no path was checked."""

    ok: bool
    reason: str = ""
    min_clearance_mm: float | None = None
    nearest: str = ""  # the nearest pair of parts along the move, e.g. "store nose / pylon"
    between: bool = False  # both ends are clear but the path between them is not


def check_moves(
    rig: Rig, starts_mm: np.ndarray, ends_mm: np.ndarray, thetas_deg: np.ndarray
) -> list[MoveCheck]:
    """The verdict on M straight moves at once, (M, 3) mover arrays (one vectorised check)."""
    starts = np.asarray(starts_mm, dtype=np.float64).reshape(-1, 3)
    ends = np.asarray(ends_mm, dtype=np.float64).reshape(-1, 3)
    thetas = np.broadcast_to(np.asarray(thetas_deg, dtype=np.float64), (len(starts),))
    results: list[MoveCheck | None] = [None] * len(starts)
    for label, movers in (("start", starts), ("target", ends)):
        refusals = check_movers(rig.workspace, movers[:, 0], movers[:, 1], movers[:, 2], thetas)
        for i, refusal in enumerate(refusals):
            if refusal is not None and results[i] is None:
                results[i] = MoveCheck(False, f"move {label} refused: {refusal.reason}")
    todo = [i for i, r in enumerate(results) if r is None]
    if todo:
        try:
            scene = scene_for(rig)
        except CtsCoreError as exc:
            return [r or MoveCheck(False, str(exc)) for r in results]
        path = path_clearance(scene, starts[todo], ends[todo], thetas[todo])
        for k, i in enumerate(todo):
            ok = bool(path.safe[k])
            between = int(path.status[k]) in (PATH_UNSAFE, UNPROVEN)
            reason = "" if ok else path.reason(k)
            clearance = float(path.min_clearance_mm[k])
            results[i] = MoveCheck(ok, reason, clearance, path.nearest(k), between)
    return [r for r in results if r is not None]


def check_move(rig: Rig, start_mm: Movers3, end_mm: Movers3, theta_deg: float) -> MoveCheck:
    """Whether the straight mover-space move from start to end is safe, and why not."""
    return check_moves(rig, np.array([start_mm]), np.array([end_mm]), np.array([theta_deg]))[0]


class MoveGate:
    """`check_moves` on whole-step moves, remembering every verdict.

    Step motors end exactly on their commanded steps, so a move is known by
    its start and end step counts and the theta it is made at: the same key
    always gets the same verdict, computed once.
    """

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self._known: dict[MoveKey, MoveCheck] = {}

    def to_mm(self, steps: np.ndarray) -> np.ndarray:
        """Step counts (..., 3) in millimetres, as Status.steps_mm reads them."""
        return step_rows_to_movers(steps, self.rig.steps_per_mm)

    def check_many(self, keys: list[MoveKey]) -> list[MoveCheck]:
        """The verdict on every move, those not yet known checked in one batch."""
        fresh = [k for k in dict.fromkeys(keys) if k not in self._known]
        if fresh:
            starts = self.to_mm(np.array([k[0] for k in fresh]))
            ends = self.to_mm(np.array([k[1] for k in fresh]))
            thetas = np.array([k[2] for k in fresh], dtype=np.float64)
            for key, result in zip(fresh, check_moves(self.rig, starts, ends, thetas), strict=True):
                self._known[key] = result
        return [self._known[k] for k in keys]

    def check_positions(self, positions: list[tuple[Steps3, float]]) -> list[MoveCheck]:
        """The verdict on standing still at each (steps, theta): the pose itself, as a
        move's end would be judged, in one batch."""
        if not positions:
            return []
        mm = self.to_mm(np.array([p[0] for p in positions]))
        thetas = np.array([p[1] for p in positions], dtype=np.float64)
        refusals = check_movers(self.rig.workspace, mm[:, 0], mm[:, 1], mm[:, 2], thetas)
        pose = pose_clearance(scene_for(self.rig), mm[:, 0], mm[:, 1], mm[:, 2], thetas)
        results = []
        for i, refusal in enumerate(refusals):
            if refusal is not None:
                results.append(MoveCheck(False, f"move target refused: {refusal.reason}"))
                continue
            reason = pose.reason(i)
            results.append(
                MoveCheck(
                    not reason,
                    f"end point: {reason}" if reason else "",
                    float(pose.clearance_mm[i]),
                    pose.nearest(i),
                )
            )
        return results

    def check(self, start_steps: Steps3, end_steps: Steps3, theta_deg: float) -> MoveCheck:
        """The verdict on one move (from memory when the route already asked)."""
        return self.check_many([(start_steps, end_steps, float(theta_deg))])[0]
