"""Path clearance: a move between two mover vectors is safe only when all of it is.

All three movers follow one progress profile u(t) from 0 to 1
(`cts_core.motion`), so a move is exactly the straight line
q(u) = q0 + u (q1 - q0) in mover space, at fixed theta. Strokes and the rail
travel are intervals in dx, dyf, dym and in s = (dym - dyf) / L, all linear
in u, so a line between two points inside the workspace stays inside it.

Why sampling cannot miss a violation (docs/collision.md has the derivation):

1. The sting, its tip and the store are one rigid body: every point of it is
   p = P1 + R(beta) r with r fixed for a given theta (alpha = theta - beta).
2. Along the move s is linear in u, so |s| <= s_max = max(|s0|, |s1|), and
   |dbeta/du| = |ds/du| / cos(beta) <= |d(dym - dyf)| / (L sqrt(1 - s_max^2)) = w.
   P1 = (dx - h (1 - cos beta), (dyf + dym) / 2) + const, so
   |dP1/du| <= hypot(|d dx| + h s_max w, |d dyf + d dym| / 2) = v1.
3. Hence |dp/du| <= v1 + w |r| <= V = v1 + w R, R the largest |r| over the
   vertices of the store outline, P2 and P_M (every other point of the
   moving parts is a convex combination of these, so its |r| is no larger).
4. Clearance is a distance to fixed sets (minus constants), so it changes no
   faster than the points move: on [ua, ub] with clearances ca, cb at the
   ends, c(u) >= max(ca - V (u - ua), cb - V (ub - u)) >= (ca + cb - V l) / 2
   with l = ub - ua. When that bound is >= margin the interval is proven
   clear; otherwise it is bisected. A sample below the margin proves the
   move unsafe. An interval still unproven when V l is below
   `resolution_mm` is refused: the path runs within that of the margin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .clearance import PoseClearance, pose_clearance
from .scene import Scene

if TYPE_CHECKING:
    from .kinematics import BoolArray, FloatArray, IntArray

SAFE, START_UNSAFE, END_UNSAFE, PATH_UNSAFE, UNPROVEN = range(5)


@dataclass(frozen=True, eq=False)
class PathClearance:
    """Clearance of M moves.

    `min_clearance_mm` is the lowest clearance sampled along the move, end
    points included (the true minimum is no higher); `proven_clearance_mm` is
    a proven lower bound of the whole path (NaN where the move is refused),
    within `tolerance_mm` of the sampled minimum. `worst_u` is the fraction of
    the move where the lowest sample lies, `x_mm`, `y_mm` the nearest point
    of the moving part there, `status` one of SAFE, START_UNSAFE, END_UNSAFE,
    PATH_UNSAFE, UNPROVEN. `samples` counts the poses checked.
    """

    status: IntArray
    min_clearance_mm: FloatArray
    proven_clearance_mm: FloatArray
    worst_u: FloatArray
    moving_code: IntArray
    fixed_code: IntArray
    x_mm: FloatArray
    y_mm: FloatArray
    names: tuple[str, ...]
    margin_mm: float
    samples: int

    @property
    def safe(self) -> BoolArray:
        safe: BoolArray = self.status == SAFE
        return safe

    def nearest(self, i: int) -> str:
        return f"{self.names[self.moving_code[i]]} / {self.names[self.fixed_code[i]]}"

    def reason(self, i: int) -> str:
        """Why move i is refused, for a person; empty when it is safe."""
        status = int(self.status[i])
        if status == SAFE:
            return ""
        moving, fixed = self.names[self.moving_code[i]], self.names[self.fixed_code[i]]
        c = float(self.min_clearance_mm[i])
        where = f"at x={self.x_mm[i]:.1f} mm, y={self.y_mm[i]:.1f} mm"
        if status in (START_UNSAFE, END_UNSAFE):
            end = "start" if status == START_UNSAFE else "end"
            verb = "collides with" if c <= 0 else f"is {c:.2f} mm from"
            return f"{end} point: {moving} {verb} {fixed} {where} (margin {self.margin_mm:g} mm)"
        share = f"{self.worst_u[i]:.0%} of the way"
        if status == UNPROVEN:
            return (
                f"path cannot be proven clear: {moving} runs within the margin's resolution of "
                f"{fixed} {where}, {share}"
            )
        if c <= 0:
            return f"path hits {fixed}: {moving} {where}, {share}"
        return (
            f"path comes within {c:.2f} mm of {fixed} (margin {self.margin_mm:g} mm): "
            f"{moving} {where}, {share}"
        )


def speed_bound_mm(
    scene: Scene, start_mm: FloatArray, end_mm: FloatArray, theta_deg: FloatArray
) -> FloatArray:
    """V: no point of any moving part travels more than V * du along a move (mm, shape (M,))."""
    g = scene.geometry
    d = end_mm - start_mm
    s0 = (start_mm[:, 2] - start_mm[:, 1]) / g.support_length_mm
    s1 = (end_mm[:, 2] - end_mm[:, 1]) / g.support_length_mm
    s_max = np.maximum(np.abs(s0), np.abs(s1))
    c_min = np.sqrt(np.clip(1.0 - s_max * s_max, 1e-12, 1.0))
    w = np.abs(d[:, 2] - d[:, 1]) / (g.support_length_mm * c_min)
    v1 = np.hypot(np.abs(d[:, 0]) + g.half_support_mm * s_max * w, np.abs(d[:, 1] + d[:, 2]) / 2)
    # Every moving point is p = P1 + R(beta) r, r = P2 offset + R(-theta)(tip + v).
    th = np.radians(np.asarray(theta_deg, dtype=np.float64) + g.theta_offset_deg)
    body = np.vstack(([0.0, 0.0], scene.store.vertices_mm))  # P_M, then the store
    bx = body[:, 0][None, :] - g.sting_tip_mm
    by = body[:, 1][None, :]
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    rx = -g.sting_sx_mm + c * bx + s * by  # R(-theta) = [[c, s], [-s, c]]
    ry = -g.sting_sy_mm - s * bx + c * by
    lever = np.maximum(np.hypot(rx, ry).max(axis=1), np.hypot(g.sting_sx_mm, g.sting_sy_mm))
    # A relative 1e-9 covers the rounding of all the above.
    bound: FloatArray = (v1 + w * lever) * (1.0 + 1e-9)
    return bound


def path_clearance(
    scene: Scene,
    start_mm: npt.ArrayLike,
    end_mm: npt.ArrayLike,
    theta_deg: float | FloatArray,
    *,
    tolerance_mm: float = 1.0,
    resolution_mm: float = 0.01,
) -> PathClearance:
    """Check M straight moves in mover space, start_mm and end_mm of shape (M, 3) or (3,).

    Columns are dx_mm, dyf_mm, dym_mm. Any start and end may be given: the
    first move from home, the moves between points, the move back. Refines
    until every move is proven clear (and its proven bound is within
    `tolerance_mm` of the lowest sample) or shown unsafe.
    """
    q0 = np.atleast_2d(np.asarray(start_mm, dtype=np.float64))
    q1 = np.atleast_2d(np.asarray(end_mm, dtype=np.float64))
    q0, q1 = np.broadcast_arrays(q0, q1)
    m = len(q0)
    theta = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (m,))
    speed = speed_bound_mm(scene, q0, q1, theta)
    margin = scene.margin_mm
    # A plan's points are the end of one move and the start of the next: check each once.
    both = np.column_stack((np.concatenate((q0, q1)), np.concatenate((theta, theta))))
    unique, back = np.unique(both, axis=0, return_inverse=True)
    ends = _take(_at(scene, unique[:, :3], unique[:, 3]), back.ravel())
    c0, c1 = ends.clearance_mm[:m], ends.clearance_mm[m:]
    first_worse = c1 < c0
    worst = _Worst(ends, m, first_worse)
    status = np.where(c0 < margin, START_UNSAFE, np.where(c1 < margin, END_UNSAFE, SAFE))
    proven = np.full(m, np.inf)
    samples = len(unique)
    # Open intervals: move index, ends in u, clearance at the ends.
    idx = np.flatnonzero(status == SAFE)
    ua, ub, ca, cb = np.zeros(idx.size), np.ones(idx.size), c0[idx], c1[idx]
    while idx.size:
        length = ub - ua
        bound = 0.5 * (ca + cb - speed[idx] * length)
        fine = speed[idx] * length <= resolution_mm
        done = (bound >= margin) & ((bound >= worst.clearance[idx] - tolerance_mm) | fine)
        np.minimum.at(proven, idx[done], bound[done])
        stuck = fine & (bound < margin)
        status[idx[stuck]] = UNPROVEN
        keep = ~done & ~stuck & (status[idx] == SAFE)
        idx, ua, ub, ca, cb = idx[keep], ua[keep], ub[keep], ca[keep], cb[keep]
        if idx.size == 0:
            break
        mid = 0.5 * (ua + ub)
        q = q0[idx] + mid[:, None] * (q1[idx] - q0[idx])
        at = _at(scene, q, theta[idx])
        samples += idx.size
        cm = at.clearance_mm
        worst.update(idx, mid, at)
        status[idx[cm < margin]] = PATH_UNSAFE
        idx = np.concatenate((idx, idx))
        ua, ub = np.concatenate((ua, mid)), np.concatenate((mid, ub))
        ca, cb = np.concatenate((ca, cm)), np.concatenate((cm, cb))
    proven = np.where(status == SAFE, proven, np.nan)
    return PathClearance(
        status=status,
        min_clearance_mm=worst.clearance,
        proven_clearance_mm=proven,
        worst_u=worst.u,
        moving_code=worst.moving,
        fixed_code=worst.fixed,
        x_mm=worst.x,
        y_mm=worst.y,
        names=scene.names,
        margin_mm=margin,
        samples=samples,
    )


def _at(scene: Scene, q: FloatArray, theta: FloatArray) -> PoseClearance:
    return pose_clearance(scene, q[:, 0], q[:, 1], q[:, 2], theta)


def _take(pc: PoseClearance, rows: IntArray) -> PoseClearance:
    return PoseClearance(
        pc.clearance_mm[rows],
        pc.moving_code[rows],
        pc.fixed_code[rows],
        pc.x_mm[rows],
        pc.y_mm[rows],
        names=pc.names,
        margin_mm=pc.margin_mm,
    )


class _Worst:
    """The lowest sample of each move so far, and where it lies."""

    def __init__(self, ends: PoseClearance, m: int, second: BoolArray) -> None:
        pick = np.where(second, np.arange(m) + m, np.arange(m))
        self.clearance = ends.clearance_mm[pick].copy()
        self.u = second.astype(np.float64)
        self.moving = ends.moving_code[pick].copy()
        self.fixed = ends.fixed_code[pick].copy()
        self.x = ends.x_mm[pick].copy()
        self.y = ends.y_mm[pick].copy()

    def update(self, idx: IntArray, u: FloatArray, at: PoseClearance) -> None:
        # Several samples of one move may arrive at once: take each move's lowest.
        order = np.lexsort((at.clearance_mm, idx))
        idx_s = idx[order]
        first = np.ones(idx_s.size, dtype=bool)
        first[1:] = idx_s[1:] != idx_s[:-1]
        rows, moves = order[first], idx_s[first]
        better = at.clearance_mm[rows] < self.clearance[moves]
        rows, moves = rows[better], moves[better]
        self.clearance[moves] = at.clearance_mm[rows]
        self.u[moves] = u[rows]
        self.moving[moves] = at.moving_code[rows]
        self.fixed[moves] = at.fixed_code[rows]
        self.x[moves] = at.x_mm[rows]
        self.y[moves] = at.y_mm[rows]
