"""Pose clearance: how far every moving part stays from every fixed part.

Moving parts: the store outline (grown by its chord tolerance) and the two
sting capsules (P1-P2, P2-P_M, from `kinematics.nodes`). Fixed parts: the
lower wall (a half-plane), the upper-wall plates whose end faces are the
access hole's edges, the parent bodies. Clearance is the smallest
distance between a moving and a fixed part, minus the capsule radii and the
chord tolerances: negative where parts overlap. A pose is safe when it is at
least the rig's margin.

Every function here is vectorised over poses: a plan of 10,000 points and
the samples of its paths are checked in a few numpy passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .kinematics import nodes
from .scene import LOWER_WALL, MOVING_STING, MOVING_TIP, CodedOutline, Scene
from .shapes import points_in_polygon

if TYPE_CHECKING:
    from .kinematics import BoolArray, FloatArray, IntArray, Number

# Poses are checked in chunks so the (poses x edges x edges) arrays stay small.
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class PoseClearance:
    """Clearance of each of N poses and the nearest pair of parts.

    `x_mm`, `y_mm` locate the nearest point of the moving part (model frame).
    """

    clearance_mm: FloatArray
    moving_code: IntArray
    fixed_code: IntArray
    x_mm: FloatArray
    y_mm: FloatArray
    names: tuple[str, ...]
    margin_mm: float

    @property
    def safe(self) -> BoolArray:
        """True where the clearance is at least the margin."""
        return self.clearance_mm >= self.margin_mm

    def nearest(self, i: int) -> str:
        """The nearest pair of pose i, e.g. "store nose / lower wall"."""
        return f"{self.names[self.moving_code[i]]} / {self.names[self.fixed_code[i]]}"

    def reason(self, i: int) -> str:
        """Why pose i is refused; empty when it is safe."""
        c = float(self.clearance_mm[i])
        if c >= self.margin_mm:
            return ""
        moving, fixed = self.names[self.moving_code[i]], self.names[self.fixed_code[i]]
        where = f"at x={self.x_mm[i]:.1f} mm, y={self.y_mm[i]:.1f} mm"
        if c <= 0.0:
            return f"{moving} collides with {fixed} {where}"
        return f"{moving} comes within {c:.2f} mm of {fixed} {where} (margin {self.margin_mm:g} mm)"


@dataclass(frozen=True, eq=False)
class _Candidate:
    clearance: FloatArray
    moving: IntArray
    fixed: IntArray
    x: FloatArray
    y: FloatArray


def pose_clearance(
    scene: Scene, dx_mm: Number, dyf_mm: Number, dym_mm: Number, theta_deg: Number
) -> PoseClearance:
    """Clearance of the poses reached by these movers (broadcast, flattened to N poses).

    Raises KinematicsError where the support cannot span the movers; check
    workspace limits (`cts_core.limits.check_movers`) first.
    """
    arrays = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (dx_mm, dyf_mm, dym_mm))
    )
    dx, dyf, dym = (a.ravel() for a in arrays)
    theta = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), np.shape(arrays[0])).ravel()
    parts = [
        _pose_chunk(
            scene,
            dx[i : i + _CHUNK],
            dyf[i : i + _CHUNK],
            dym[i : i + _CHUNK],
            theta[i : i + _CHUNK],
        )
        for i in range(0, dx.size, _CHUNK)
    ]
    return PoseClearance(
        clearance_mm=np.concatenate([p.clearance for p in parts]),
        moving_code=np.concatenate([p.moving for p in parts]),
        fixed_code=np.concatenate([p.fixed for p in parts]),
        x_mm=np.concatenate([p.x for p in parts]),
        y_mm=np.concatenate([p.y for p in parts]),
        names=scene.names,
        margin_mm=scene.margin_mm,
    )


def _rotate(points: FloatArray, cos_a: FloatArray, sin_a: FloatArray) -> FloatArray:
    """Rotate body points (K, 2) by per-pose angles -> (P, K, 2)."""
    x, y = points[:, 0][None, :], points[:, 1][None, :]
    c, s = cos_a[:, None], sin_a[:, None]
    turned: FloatArray = np.stack((c * x - s * y, s * x + c * y), axis=-1)
    return turned


def store_vertices(scene: Scene, pm: FloatArray, alpha_deg: FloatArray) -> FloatArray:
    """The store outline in the model frame for each pose: (P, K, 2).

    The body frame turns by -alpha: nose up for alpha > 0 (see cts_core.scene).
    """
    a = np.radians(alpha_deg)
    return pm[:, None, :] + _rotate(scene.store.vertices_mm, np.cos(a), -np.sin(a))


def _pose_chunk(
    scene: Scene, dx: FloatArray, dyf: FloatArray, dym: FloatArray, theta: FloatArray
) -> _Candidate:
    n = nodes(dx, dyf, dym, theta, scene.geometry)
    p1 = np.stack((n.p1_x_mm, n.p1_y_mm), axis=-1)
    p2 = np.stack((n.p2_x_mm, n.p2_y_mm), axis=-1)
    pm = np.stack((n.pm_x_mm, n.pm_y_mm), axis=-1)
    store = store_vertices(scene, pm, np.asarray(n.alpha_deg))
    sting_code, tip_code = scene.code(MOVING_STING), scene.code(MOVING_TIP)
    capsules: tuple[tuple[FloatArray, FloatArray, float, int], ...] = (
        (p1, p2, scene.sting_radius_mm, sting_code),
        (p2, pm, scene.tip_radius_mm, tip_code),
    )
    best = _combine([_store_floor(scene, store)] + [_capsule_floor(scene, *c) for c in capsules])
    # Every (moving, fixed) pair gets a cheap lower bound first, the gap between
    # bounding boxes; only poses where it is below the best clearance so far get
    # the exact distance, nearest pairs first so the cut bites early. The store
    # has a second filter, the capsule that holds it; exact store-to-polygon
    # distances (the costly pair) run only where that capsule is near enough.
    # Bounds never exceed the exact clearance where it is positive, so no
    # nearest pair is skipped.
    lo, hi = store.min(axis=1), store.max(axis=1)
    boxes = [(np.minimum(a, b) - r, np.maximum(a, b) + r) for a, b, r, _ in capsules]
    boxes.append((lo - scene.store.tolerance_mm, hi + scene.store.tolerance_mm))
    found: list[tuple[int, CodedOutline, FloatArray]] = []
    for part in scene.fixed:
        f_lo, f_hi = _fixed_box(part)
        for which, (b_lo, b_hi) in enumerate(boxes):
            found.append((which, part, _box_gap(b_lo, b_hi, f_lo, f_hi)))
    # Each pair's median gap orders the pairs, nearest first (all at once: one call).
    medians = np.median(np.stack([gap for _, _, gap in found]), axis=1)
    pairs = [
        (float(m), which, part, gap) for m, (which, part, gap) in zip(medians, found, strict=True)
    ]
    hull_a, hull_b = _store_axis(scene, pm, np.asarray(n.alpha_deg))
    for _, which, part, gap in sorted(pairs, key=lambda p: p[0]):
        # Against a negative best (an overlap) every pair whose boxes touch is
        # computed, so that the deepest overlap is found whatever the order.
        need = np.flatnonzero(gap <= np.maximum(best.clearance, 0.0))
        if need.size == 0:
            continue
        if which < len(capsules):
            a, b, r, code = capsules[which]
            best = _merge(best, need, _capsule_polygon(a[need], b[need], r, code, part))
            continue
        hull = _capsule_polygon(hull_a[need], hull_b[need], scene.store_hull_radius_mm, 0, part)
        need = need[hull.clearance <= np.maximum(best.clearance[need], 0.0)]
        if need.size:
            best = _merge(best, need, _polygon_polygon(store[need], scene.store, part))
    return best


def _store_axis(
    scene: Scene, pm: FloatArray, alpha_deg: FloatArray
) -> tuple[FloatArray, FloatArray]:
    a = np.radians(alpha_deg)
    ends = _rotate(scene.store_hull_axis_mm, np.cos(a), -np.sin(a))
    return pm + ends[:, 0], pm + ends[:, 1]


def _box_gap(lo: FloatArray, hi: FloatArray, f_lo: FloatArray, f_hi: FloatArray) -> FloatArray:
    # Distance between axis-aligned boxes: a lower bound of the distance between
    # anything inside them.
    d = np.maximum(0.0, np.maximum(f_lo - hi, lo - f_hi))
    gap: FloatArray = np.hypot(d[:, 0], d[:, 1])
    return gap


def _store_floor(scene: Scene, store: FloatArray) -> _Candidate:
    y = store[..., 1]
    i = np.argmin(y, axis=1)
    rows = np.arange(len(i))
    clearance = y[rows, i] - scene.floor_y_mm - scene.store.tolerance_mm
    return _Candidate(
        clearance,
        scene.store.vertex_codes[i],
        _full(i, scene.code(LOWER_WALL)),
        store[rows, i, 0],
        store[rows, i, 1],
    )


def _capsule_floor(scene: Scene, a: FloatArray, b: FloatArray, r: float, code: int) -> _Candidate:
    lower = np.where((a[:, 1] <= b[:, 1])[:, None], a, b)
    clearance = lower[:, 1] - scene.floor_y_mm - r
    return _Candidate(
        clearance,
        _full(clearance, code),
        _full(clearance, scene.code(LOWER_WALL)),
        lower[:, 0],
        lower[:, 1],
    )


def _full(like: npt.ArrayLike, code: int) -> IntArray:
    return np.full(np.shape(like), code, dtype=np.int64)


def _pt_seg2(
    px: FloatArray,
    py: FloatArray,
    ax: FloatArray,
    ay: FloatArray,
    ex: FloatArray,
    ey: FloatArray,
    inv: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Squared distance from points to segments a + t e, t in [0, 1] (components, broadcast).

    `inv` is 1 / |e|^2 (0 for a degenerate segment). Components instead of
    (..., 2) arrays: numpy's reductions over a last axis of 2 cost more than
    the arithmetic.
    """
    wx, wy = px - ax, py - ay
    t = np.clip((wx * ex + wy * ey) * inv, 0.0, 1.0)
    dx, dy = wx - t * ex, wy - t * ey
    return dx * dx + dy * dy, t


def _inv_len2(ex: FloatArray, ey: FloatArray) -> FloatArray:
    n = ex * ex + ey * ey
    return np.where(n > 0.0, 1.0 / np.where(n > 0.0, n, 1.0), 0.0)


def _crosses(
    ax: FloatArray,
    ay: FloatArray,
    ex: FloatArray,
    ey: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    fx: FloatArray,
    fy: FloatArray,
) -> BoolArray:
    """Segment a + s e properly crosses segment c + t f (components, broadcast).

    Touching and collinear overlaps are not counted: there an end point lies
    on the other segment, so the point-to-segment distances are already zero.
    """
    acx, acy = cx - ax, cy - ay
    o1 = ex * acy - ey * acx
    o2 = ex * (acy + fy) - ey * (acx + fx)
    o3 = fx * (-acy) - fy * (-acx)
    o4 = fx * (ey - acy) - fy * (ex - acx)
    return (o1 * o2 < 0.0) & (o3 * o4 < 0.0)


@lru_cache(maxsize=64)  # a fixed part never moves: its box and edges are computed once
def _fixed_box(part: CodedOutline) -> tuple[FloatArray, FloatArray]:
    lo: FloatArray = part.vertices_mm.min(axis=0) - part.tolerance_mm
    hi: FloatArray = part.vertices_mm.max(axis=0) + part.tolerance_mm
    return lo, hi


@lru_cache(maxsize=64)
def _fixed_edges(
    part: CodedOutline,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    a, b = part.edges_mm
    ex, ey = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return a[:, 0], a[:, 1], ex, ey, _inv_len2(ex, ey)


def _capsule_polygon(
    a: FloatArray, b: FloatArray, r: float, code: int, part: CodedOutline
) -> _Candidate:
    """A capsule (segments a-b, (P, 2), radius r) against one fixed polygon."""
    fax, fay, fex, fey, finv = _fixed_edges(part)  # (J,)
    J = len(fax)
    ax, ay = a[:, 0:1], a[:, 1:2]
    ex, ey = b[:, 0:1] - ax, b[:, 1:2] - ay  # (P, 1)
    da, _ = _pt_seg2(ax, ay, fax, fay, fex, fey, finv)  # moving ends vs fixed edges
    db, _ = _pt_seg2(ax + ex, ay + ey, fax, fay, fex, fey, finv)
    dv, t = _pt_seg2(fax, fay, ax, ay, ex, ey, _inv_len2(ex, ey))  # fixed vertices vs segment
    flat = np.concatenate((da, db, dv), axis=1)  # (P, 3J)
    k = np.argmin(flat, axis=1)
    rows = np.arange(len(a))
    dist = np.sqrt(flat[rows, k])
    kind, j = k // J, k % J
    tw = np.where(kind == 0, 0.0, np.where(kind == 1, 1.0, t[rows, j]))
    wx, wy = ax[:, 0] + tw * ex[:, 0], ay[:, 0] + tw * ey[:, 0]
    fcode = np.where(kind == 2, part.vertex_codes[j], part.edge_codes[j])
    crossing = _crosses(ax, ay, ex, ey, fax, fay, fex, fey).any(axis=1)
    inside = points_in_polygon(a, part.vertices_mm) | points_in_polygon(b, part.vertices_mm)
    dist = np.where(inside, -dist, np.where(crossing, 0.0, dist))
    clearance = dist - r - part.tolerance_mm
    return _Candidate(clearance, _full(clearance, code), fcode, wx, wy)


def _polygon_polygon(store: FloatArray, moving: CodedOutline, part: CodedOutline) -> _Candidate:
    """The store outline (P, K, 2) against one fixed polygon (J, 2).

    Two closed polygons whose edges do not cross are nearest at a vertex of
    one of them; if they cross, or one holds the other, they overlap.
    """
    P = store.shape[0]
    fax, fay, fex, fey, finv = _fixed_edges(part)  # (J,)
    J = len(fax)
    sx, sy = store[..., 0], store[..., 1]  # (P, K)
    # Each store edge, vertex k to k + 1 (np.roll(s, -1, axis=1) - s, without its cost).
    sex = np.concatenate((sx[:, 1:], sx[:, :1]), axis=1) - sx
    sey = np.concatenate((sy[:, 1:], sy[:, :1]), axis=1) - sy
    # Store vertices against fixed edges: (P, K, J).
    d1, _ = _pt_seg2(sx[..., None], sy[..., None], fax, fay, fex, fey, finv)
    # Fixed vertices against store edges: (P, K, J) with k the store edge.
    d2, t2 = _pt_seg2(
        fax,
        fay,
        sx[..., None],
        sy[..., None],
        sex[..., None],
        sey[..., None],
        _inv_len2(sex, sey)[..., None],
    )
    rows = np.arange(P)
    k1 = np.argmin(d1.reshape(P, -1), axis=1)
    k2 = np.argmin(d2.reshape(P, -1), axis=1)
    m1 = d1.reshape(P, -1)[rows, k1]
    m2 = d2.reshape(P, -1)[rows, k2]
    first = m1 <= m2
    dist = np.sqrt(np.where(first, m1, m2))
    vi, ej = k1 // J, k1 % J  # store vertex, fixed edge
    ek, fj = k2 // J, k2 % J  # store edge, fixed vertex
    tw = t2.reshape(P, -1)[rows, k2]
    wx = np.where(first, sx[rows, vi], sx[rows, ek] + tw * sex[rows, ek])
    wy = np.where(first, sy[rows, vi], sy[rows, ek] + tw * sey[rows, ek])
    mcode = np.where(first, moving.vertex_codes[vi], moving.edge_codes[ek])
    fcode = np.where(first, part.edge_codes[ej], part.vertex_codes[fj])
    crossing = _crosses(
        sx[..., None], sy[..., None], sex[..., None], sey[..., None], fax, fay, fex, fey
    ).any(axis=(1, 2))
    inside = points_in_polygon(store[:, 0], part.vertices_mm)
    holds = _points_in_polygons(np.broadcast_to(part.vertices_mm[0], (P, 2)), store)
    dist = np.where(inside | holds, -dist, np.where(crossing, 0.0, dist))
    clearance = dist - moving.tolerance_mm - part.tolerance_mm
    return _Candidate(clearance, mcode, fcode, wx, wy)


def _points_in_polygons(p: FloatArray, polygons: FloatArray) -> BoolArray:
    """Point p[i] (P, 2) strictly inside polygon polygons[i] (P, K, 2): even-odd rule."""
    px, py = p[:, 0][:, None], p[:, 1][:, None]
    ax, ay = polygons[..., 0], polygons[..., 1]
    bx = np.concatenate((ax[:, 1:], ax[:, :1]), axis=1)
    by = np.concatenate((ay[:, 1:], ay[:, :1]), axis=1)
    straddles = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = ax + (py - ay) * (bx - ax) / (by - ay)
    inside: BoolArray = (np.count_nonzero(straddles & (px < x_at), axis=1) % 2) == 1
    return inside


def _combine(cands: list[_Candidate]) -> _Candidate:
    c = np.stack([k.clearance for k in cands])
    i = np.argmin(c, axis=0)
    cols = np.arange(c.shape[1])

    def pick(field: str) -> npt.NDArray[Any]:
        picked: npt.NDArray[Any] = np.stack([getattr(k, field) for k in cands])[i, cols]
        return picked

    return _Candidate(c[i, cols], pick("moving"), pick("fixed"), pick("x"), pick("y"))


def _merge(best: _Candidate, rows: IntArray, new: _Candidate) -> _Candidate:
    better = new.clearance < best.clearance[rows]
    take = rows[better]
    out = {f: getattr(best, f).copy() for f in ("clearance", "moving", "fixed", "x", "y")}
    for f in out:
        out[f][take] = getattr(new, f)[better]
    return _Candidate(**out)
