"""The one gate every commanded move passes: nothing moves along an unchecked path.

A move is the straight line in mover space from where the movers are to the
target (cts_core.motion). It is allowed only when both ends are inside the
workspace (which is convex in mover space, so the whole line is) and the
collision envelope proves the whole path clear by the rig's margin
(cts_core.paths: sampling with a proven bound, docs/collision.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cts_core.errors import CtsCoreError
from cts_core.limits import check_movers
from cts_core.paths import path_clearance
from cts_core.rig import Rig
from cts_core.scene import scene_for

Movers3 = tuple[float, float, float]


@dataclass(frozen=True)
class MoveCheck:
    ok: bool
    reason: str = ""
    min_clearance_mm: float | None = None


def check_move(rig: Rig, start_mm: Movers3, end_mm: Movers3, theta_deg: float) -> MoveCheck:
    """Whether the straight mover-space move from start to end is safe, and why not."""
    return check_moves(rig, [(start_mm, end_mm, theta_deg)])[0]


def check_moves(rig: Rig, moves: list[tuple[Movers3, Movers3, float]]) -> list[MoveCheck]:
    """`check_move` for many moves at once (one vectorised path check)."""
    results: list[MoveCheck | None] = [None] * len(moves)
    if not moves:
        return []
    thetas = np.array([m[2] for m in moves], dtype=float)
    for label, column in (("start", 0), ("target", 1)):
        movers = np.array([m[column] for m in moves], dtype=float)
        refusals = check_movers(rig.workspace, *movers.T, thetas)
        for i, refusal in enumerate(refusals):
            if refusal is not None and results[i] is None:
                results[i] = MoveCheck(False, f"move {label} refused: {refusal.reason}")
    todo = [i for i, r in enumerate(results) if r is None]
    if todo:
        try:
            scene = scene_for(rig)
        except CtsCoreError as exc:
            return [r or MoveCheck(False, str(exc)) for r in results]
        starts = np.array([moves[i][0] for i in todo], dtype=float)
        ends = np.array([moves[i][1] for i in todo], dtype=float)
        path = path_clearance(scene, starts, ends, thetas[todo])
        for k, i in enumerate(todo):
            clearance = float(path.min_clearance_mm[k])
            ok = bool(path.safe[k])
            results[i] = MoveCheck(ok, "" if ok else path.reason(k), clearance)
    return results  # type: ignore[return-value]


class MoveGate:
    """`check_move` with the moves the runner expects to make checked ahead, in one batch.

    A campaign's moves are known before it starts: from where the movers are,
    through every planned point (and its approach waypoint) and park. Step
    motors end exactly on their commanded steps, so when the movers are where
    expected the move is the very move already checked, and its result is
    reused. Any other move (after a fault, a skip, an operator jog) is checked
    when it is asked for. Either way the same proof decides.
    """

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self._known: dict[tuple[Movers3, Movers3, float], MoveCheck] = {}

    def prefetch(self, moves: list[tuple[Movers3, Movers3, float]]) -> None:
        fresh = [m for m in dict.fromkeys(moves) if m not in self._known]
        for move, result in zip(fresh, check_moves(self.rig, fresh), strict=True):
            self._known[move] = result

    def check(self, start_mm: Movers3, end_mm: Movers3, theta_deg: float) -> MoveCheck:
        key = (tuple(start_mm), tuple(end_mm), float(theta_deg))
        known = self._known.get(key)  # type: ignore[arg-type]
        return known if known is not None else check_move(self.rig, start_mm, end_mm, theta_deg)
