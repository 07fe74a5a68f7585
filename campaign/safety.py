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
    for label, movers in (("start", start_mm), ("target", end_mm)):
        refusal = check_movers(rig.workspace, *movers, theta_deg)[0]
        if refusal is not None:
            return MoveCheck(False, f"move {label} refused: {refusal.reason}")
    try:
        scene = scene_for(rig)
    except CtsCoreError as exc:
        return MoveCheck(False, str(exc))
    path = path_clearance(scene, np.asarray(start_mm, float), np.asarray(end_mm, float), theta_deg)
    clearance = float(path.min_clearance_mm[0])
    if not path.safe[0]:
        return MoveCheck(False, path.reason(0), clearance)
    return MoveCheck(True, "", clearance)
