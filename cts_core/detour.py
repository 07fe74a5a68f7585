"""Detours: when a direct move is unsafe, one intermediate pose that makes it safe.

A detour is only ever proposed, never taken silently: the result says which
it is, and the caller (`cts plan`) shows it to the operator. Both legs are
checked like any move (`cts_core.paths.path_clearance`), and the
intermediate pose against the workspace limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .kinematics import forward, inverse
from .limits import Workspace, check_movers
from .paths import END_UNSAFE, START_UNSAFE, PathClearance, path_clearance
from .scene import Scene

if TYPE_CHECKING:
    from .kinematics import FloatArray

# Where to look, in pose space around the two end points: retreat in y by
# these amounts (mm), and alpha 0 as well as the end points' alphas.
_Y_SHIFTS_MM = (0.0, -10.0, 10.0, -20.0, 20.0, -40.0, 40.0, -80.0, 80.0)


@dataclass(frozen=True, eq=False)
class Detour:
    """The outcome for one move.

    kind: "direct" (the direct move is safe, `via_mm` is None), "detour"
    (unsafe direct, safe through `via_mm`: dx, dyf, dym of the intermediate
    pose, `via_pose` its x_mm, y_mm, alpha_deg), or "none" (no candidate
    found; the move must be refused). `min_clearance_mm` is the lower of the
    legs' sampled minima (the direct move's for "direct" and "none").
    """

    kind: str
    direct: PathClearance
    via_mm: FloatArray | None
    via_pose: tuple[float, float, float] | None
    legs: tuple[PathClearance, PathClearance] | None
    min_clearance_mm: float

    @property
    def reason(self) -> str:
        direct = self.direct.reason(0)
        if self.kind == "direct":
            return ""
        if self.kind == "none" or self.via_pose is None:
            return f"{direct}; no safe detour through one intermediate pose was found"
        x, y, a = self.via_pose
        return (
            f"{direct}; proposed detour through x={x:.1f} mm, y={y:.1f} mm, "
            f"alpha={a:.2f} deg (clearance {self.min_clearance_mm:.1f} mm)"
        )


def detour_candidates(
    start_pose: tuple[float, float, float], end_pose: tuple[float, float, float]
) -> FloatArray:
    """Intermediate poses (C, 3) to try: x_mm, y_mm, alpha_deg.

    The corners of the box spanned by the two poses (move one coordinate
    first: the classic L-shaped way round a corner), and their midpoint,
    each shifted in y and with alpha 0.
    """
    s, e = np.asarray(start_pose, dtype=np.float64), np.asarray(end_pose, dtype=np.float64)
    bases = [np.where(np.array(mask, dtype=bool), e, s) for mask in np.ndindex(2, 2, 2)]
    bases.append(0.5 * (s + e))
    out = []
    for base in bases:
        for alpha in (base[2], 0.0):
            for dy in _Y_SHIFTS_MM:
                out.append((base[0], base[1] + dy, alpha))
    unique = np.unique(np.round(np.asarray(out), 9), axis=0)
    # Drop the end points themselves: a detour through them is the direct move.
    same = np.all(np.isclose(unique, s), axis=1) | np.all(np.isclose(unique, e), axis=1)
    kept: FloatArray = unique[~same]
    return kept


def find_detour(
    scene: Scene,
    workspace: Workspace,
    start_mm: npt.ArrayLike,
    end_mm: npt.ArrayLike,
    theta_deg: float,
    candidates: npt.ArrayLike | None = None,
) -> Detour:
    """Check the direct move start_mm -> end_mm (dx, dyf, dym); if unsafe, look for a detour.

    `candidates` (C, 3) of x_mm, y_mm, alpha_deg replaces the built-in search.
    Of the candidates whose both legs are proven clear, the one with the
    largest clearance is proposed (the shortest in mover space on a tie).
    """
    q0 = np.asarray(start_mm, dtype=np.float64).reshape(3)
    q1 = np.asarray(end_mm, dtype=np.float64).reshape(3)
    direct = path_clearance(scene, q0, q1, theta_deg)
    if direct.safe[0]:
        return Detour("direct", direct, None, None, None, float(direct.min_clearance_mm[0]))
    none = Detour("none", direct, None, None, None, float(direct.min_clearance_mm[0]))
    if direct.status[0] in (START_UNSAFE, END_UNSAFE):  # no detour helps an unsafe end point
        return none
    if candidates is None:
        p0 = forward(float(q0[0]), float(q0[1]), float(q0[2]), theta_deg, scene.geometry)
        p1 = forward(float(q1[0]), float(q1[1]), float(q1[2]), theta_deg, scene.geometry)
        candidates = detour_candidates(
            (float(p0.x_mm), float(p0.y_mm), float(p0.alpha_deg)),
            (float(p1.x_mm), float(p1.y_mm), float(p1.alpha_deg)),
        )
    c = np.asarray(candidates, dtype=np.float64).reshape(-1, 3)
    if len(c) == 0:
        return none
    # Keep candidates the support can reach and the workspace allows.
    beta_ok = np.abs(theta_deg - c[:, 2]) < 89.0
    c = c[beta_ok]
    movers = inverse(c[:, 0], c[:, 1], c[:, 2], theta_deg, scene.geometry)
    via = np.column_stack((movers.dx_mm, movers.dyf_mm, movers.dym_mm)).reshape(-1, 3)
    inside = np.array(
        [r is None for r in check_movers(workspace, via[:, 0], via[:, 1], via[:, 2], theta_deg)]
    )
    via, c = via[inside], c[inside]
    if len(via) == 0:
        return none
    leg1 = path_clearance(scene, np.broadcast_to(q0, via.shape), via, theta_deg)
    leg2 = path_clearance(scene, via, np.broadcast_to(q1, via.shape), theta_deg)
    ok = leg1.safe & leg2.safe
    if not ok.any():
        return none
    score = np.minimum(leg1.min_clearance_mm, leg2.min_clearance_mm)
    length = np.linalg.norm(via - q0, axis=1) + np.linalg.norm(q1 - via, axis=1)
    order = np.lexsort((length, -score))
    best = int(order[np.flatnonzero(ok[order])[0]])
    return Detour(
        "detour",
        direct,
        via[best].copy(),
        (float(c[best, 0]), float(c[best, 1]), float(c[best, 2])),
        (_row(leg1, best), _row(leg2, best)),
        float(score[best]),
    )


def _row(pc: PathClearance, i: int) -> PathClearance:
    def pick(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
        return a[i : i + 1].copy()

    return PathClearance(
        status=pick(pc.status),
        min_clearance_mm=pick(pc.min_clearance_mm),
        proven_clearance_mm=pick(pc.proven_clearance_mm),
        worst_u=pick(pc.worst_u),
        moving_code=pick(pc.moving_code),
        fixed_code=pick(pc.fixed_code),
        x_mm=pick(pc.x_mm),
        y_mm=pick(pc.y_mm),
        names=pc.names,
        margin_mm=pc.margin_mm,
        samples=pc.samples,
    )
