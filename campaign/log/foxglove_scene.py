"""The rig as Foxglove draws it: the scene, the frames and the point markers (docs/log-format.md).

Everything here is a Foxglove well-known message as a JSON-ready dict (or, on
the hot path, JSON bytes), valid against Foxglove's published JSON Schemas
(`campaign/log/foxglove_schemas/`).

Frames. Foxglove's 3D view is z-up; the model frame (`cts_core.scene`) has X
downstream and Y up in the pitch plane, Z out of it towards the viewer who has
the flow going to the right. `/cts/frame` places `cts_model_frame` in
`world` turned +90° about x, so that

    world x = model x (downstream), world y = -model z, world z = model y (up),

and the pitch plane stands upright. Everything else is written in the model
frame, in metres: `store` (the measured pose, `/cts/pose`) and
`store_commanded` (where the leg under way is going, `/cts/pose/commanded`)
are P_M at (x, y, 0) turned about the model's z by -alpha (nose up for
alpha > 0, as in `cts_core.scene`).

Geometry comes from the rig's collision scene (`cts_core.scene.scene_for`),
the one source of the walls, parent and store outlines: each 2-D outline is
extruded across the pitch plane to a thin solid, as deep as the outline is
high (its smaller extent); the walls are translucent slabs as wide as the
section is high.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from cts_core.scene import Scene, upper_wall_outlines

WORLD_FRAME = "world"
MODEL_FRAME = "cts_model_frame"
STORE_FRAME = "store"
COMMANDED_FRAME = "store_commanded"

_MM = 1e-3  # Foxglove's lengths are metres
_HALF_SQRT2 = math.sqrt(0.5)
# Drawn lengths of the walls beyond the section, as the envelope's pictures draw them.
_WALL_UPSTREAM_MM = 150.0
_WALL_DOWNSTREAM_MM = 350.0
_FLOOR_THICKNESS_MM = 25.0

WALL_COLOUR = (0.6, 0.6, 0.62, 0.35)
PARENT_COLOUR = (0.79, 0.72, 0.61, 1.0)  # the plots' parent body, #c9b79c
STORE_COLOUR = (0.12, 0.47, 0.71, 1.0)  # the plots' measured colour, #1f77b4
STING_COLOUR = (0.35, 0.35, 0.35, 1.0)
COMMANDED_COLOUR = (1.0, 0.5, 0.05, 1.0)
IN_TOLERANCE_COLOUR = (0.17, 0.63, 0.17, 1.0)  # the plots' tolerance green, #2ca02c
OUT_OF_TOLERANCE_COLOUR = (0.84, 0.15, 0.16, 1.0)  # the plots' outside-tolerance red, #d62728
NOT_MEASURED_COLOUR = (0.55, 0.55, 0.55, 1.0)
UNDECIDED_COLOUR = (0.9, 0.7, 0.1, 1.0)  # amber: the uncertainty cannot tell in from out

_MARKER_DIAMETER_MM = 5.0


def stamp(time_ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _colour(rgba: tuple[float, float, float, float]) -> dict[str, float]:
    r, g, b, a = rgba
    return {"r": r, "g": g, "b": b, "a": a}


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": round(float(x), 6), "y": round(float(y), 6), "z": round(float(z), 6)}


_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}


def upright_frame(time_ns: int) -> dict[str, Any]:
    """`world` → `cts_model_frame`: +90° about x, so model y is world z (up)."""
    return {
        "timestamp": stamp(time_ns),
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": MODEL_FRAME,
        "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
        "rotation": {"x": _HALF_SQRT2, "y": 0.0, "z": 0.0, "w": _HALF_SQRT2},
    }


def encode_pose_frame(
    time_ns: int, child: str, x_mm: float, y_mm: float, alpha_deg: float
) -> bytes:
    """A foxglove.FrameTransform of a store frame as JSON, written directly (the hot path):
    P_M at (x, y, 0) m in the model frame, turned about its z by -alpha (nose up)."""
    values = (x_mm, y_mm, alpha_deg)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite pose {values}")
    half = -math.radians(alpha_deg) / 2.0
    sec, nsec = divmod(int(time_ns), 1_000_000_000)
    return (
        f'{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"parent_frame_id":"{MODEL_FRAME}",'
        f'"child_frame_id":{json.dumps(child)},"translation":{{"x":{x_mm / 1000.0!r},'
        f'"y":{y_mm / 1000.0!r},"z":0.0}},"rotation":{{"x":0.0,"y":0.0,'
        f'"z":{math.sin(half)!r},"w":{math.cos(half)!r}}}}}'
    ).encode()


# --- geometry -------------------------------------------------------------------------


def triangulate(vertices: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (vertex indices, counter-clockwise) covering a simple polygon: ear clipping."""
    v = np.asarray(vertices, dtype=np.float64)
    order = list(range(len(v)))
    x, y = v[:, 0], v[:, 1]
    if float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) < 0:
        order.reverse()  # clockwise: walk it the other way

    def cross(a: int, b: int, c: int) -> float:
        return float(
            (v[b, 0] - v[a, 0]) * (v[c, 1] - v[a, 1]) - (v[b, 1] - v[a, 1]) * (v[c, 0] - v[a, 0])
        )

    triangles: list[tuple[int, int, int]] = []
    while len(order) > 3:
        n = len(order)
        for k in range(n):
            a, b, c = order[k - 1], order[k], order[(k + 1) % n]
            turn = cross(a, b, c)
            if abs(turn) < 1e-12:  # collinear: drop the middle vertex, no triangle
                del order[k]
                break
            if turn < 0:
                continue  # reflex
            inside = any(
                cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0
                for p in order
                if p not in (a, b, c)
            )
            if not inside:
                triangles.append((a, b, c))
                del order[k]
                break
        else:  # not a simple polygon: fan the rest rather than loop
            triangles += [(order[0], order[i], order[i + 1]) for i in range(1, len(order) - 1)]
            return triangles
    if len(order) == 3:
        triangles.append((order[0], order[1], order[2]))
    return triangles


def extruded(
    vertices_mm: np.ndarray, depth_mm: float, rgba: tuple[float, float, float, float]
) -> dict[str, Any]:
    """A foxglove.TriangleListPrimitive: the outline (model x, y) as a solid from
    z = -depth/2 to +depth/2, in metres."""
    v = np.asarray(vertices_mm, dtype=np.float64) * _MM
    k = len(v)
    half = depth_mm * _MM / 2.0
    points = [_vec(px, py, z) for z in (half, -half) for px, py in v]
    indices: list[int] = []
    for a, b, c in triangulate(v):
        indices += [a, b, c, k + a, k + c, k + b]  # top, and bottom facing down
    for i in range(k):
        j = (i + 1) % k
        indices += [i, k + i, k + j, i, k + j, j]
    return {
        "pose": _ORIGIN,
        "points": points,
        "color": _colour(rgba),
        "colors": [],
        "indices": indices,
    }


def _depth_mm(vertices_mm: np.ndarray) -> float:
    extent = np.ptp(np.asarray(vertices_mm, dtype=np.float64), axis=0)
    return float(max(min(extent[0], extent[1]), 1.0))


def _cube(x0: float, x1: float, y0: float, y1: float, depth_mm: float) -> dict[str, Any]:
    return {
        "pose": {
            "position": _vec((x0 + x1) / 2 * _MM, (y0 + y1) / 2 * _MM, 0.0),
            "orientation": _IDENTITY,
        },
        "size": _vec(abs(x1 - x0) * _MM, abs(y1 - y0) * _MM, depth_mm * _MM),
        "color": _colour(WALL_COLOUR),
    }


def _line(
    points_mm: Sequence[tuple[float, float]],
    thickness_mm: float,
    rgba: tuple[float, float, float, float],
    kind: int = 0,
    pixels: float | None = None,
) -> dict[str, Any]:
    """A foxglove.LinePrimitive in the model plane (kind 0 strip, 1 loop), `thickness_mm`
    thick, or `pixels` wide on the screen whatever the zoom."""
    return {
        "type": kind,
        "pose": _ORIGIN,
        "thickness": thickness_mm * _MM if pixels is None else pixels,
        "scale_invariant": pixels is not None,
        "points": [_vec(x * _MM, y * _MM, 0.0) for x, y in points_mm],
        "color": _colour(rgba),
        "colors": [],
        "indices": [],
    }


def _text(
    x_mm: float,
    y_mm: float,
    text: str,
    rgba: tuple[float, float, float, float],
    font_px: float = 12.0,
) -> dict[str, Any]:
    return {
        "pose": {"position": _vec(x_mm * _MM, y_mm * _MM, 0.0), "orientation": _IDENTITY},
        "billboard": True,
        "font_size": font_px,
        "scale_invariant": True,
        "color": _colour(rgba),
        "text": text,
    }


def entity(
    entity_id: str, frame: str, time_ns: int, frame_locked: bool = False, **primitives: Any
) -> dict[str, Any]:
    """A foxglove.SceneEntity (every primitive list present, as the schema requires)."""
    lists = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
    unknown = set(primitives) - set(lists)
    if unknown:
        raise ValueError(f"unknown primitives {sorted(unknown)}")
    return {
        "timestamp": stamp(time_ns),
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        **{name: list(primitives.get(name, [])) for name in lists},
    }


def sting_points_mm(scene: Scene, theta_deg: float) -> tuple[tuple[float, float], ...]:
    """P_M, P2 and P1 in the store's body frame: the sting is rigid with the store at a given
    theta (P2 - P_M is the tip along body x; P1 - P2 is (S_X, S_Y) turned by theta plus the
    tip's mounting offset: cts_core.kinematics.nodes, turned into the body frame)."""
    g = scene.geometry
    p2 = (g.sting_tip_mm, 0.0)
    t = math.radians(theta_deg + g.theta_offset_deg)
    c, s = math.cos(t), math.sin(t)
    sx, sy = g.sting_sx_mm, g.sting_sy_mm
    p1 = (p2[0] + sx * c - sy * s, p2[1] + sx * s + sy * c)
    return (0.0, 0.0), p2, p1


@lru_cache(maxsize=8)
def _fixed_entities(scene: Scene) -> str:
    """The walls and parent bodies (they never move) as JSON, built once per scene."""
    s, hole = scene.model.section, scene.model.access_hole
    x0, x1 = s.upstream_x_mm - _WALL_UPSTREAM_MM, s.downstream_x_mm + _WALL_DOWNSTREAM_MM
    width = s.height_mm
    cubes = [_cube(x0, x1, s.floor_y_mm - _FLOOR_THICKNESS_MM, s.floor_y_mm, width)]
    for outline in upper_wall_outlines(scene.model):
        v = outline.vertices_mm
        lo, hi = max(float(v[:, 0].min()), x0), min(float(v[:, 0].max()), x1)
        cubes.append(_cube(lo, hi, float(v[:, 1].min()), float(v[:, 1].max()), width))
    top = s.ceiling_y_mm + s.upper_wall_thickness_mm
    texts = [_text((hole.x_min_mm + hole.x_max_mm) / 2, top + 15, "access hole", STING_COLOUR)]
    walls = entity("walls", MODEL_FRAME, 0, cubes=cubes, texts=texts)
    parents = [
        entity(
            body.name,
            MODEL_FRAME,
            0,
            triangles=[
                extruded(outline.vertices_mm, _depth_mm(outline.vertices_mm), PARENT_COLOUR)
            ],
        )
        for body, outline in zip(scene.model.parent, scene.fixed[2:], strict=True)
    ]
    return json.dumps([walls, *parents], separators=(",", ":"))


def scene_update(scene: Scene, theta_deg: float, time_ns: int) -> dict[str, Any]:
    """The whole scene as one foxglove.SceneUpdate: walls and access hole, the parent bodies
    (model frame), the store and its sting (frame `store`, the measured pose) and the store's
    outline at the commanded pose (frame `store_commanded`)."""
    fixed = json.loads(_fixed_entities(scene))
    for e in fixed:
        e["timestamp"] = stamp(time_ns)
    store = scene.store.vertices_mm
    sting = sting_points_mm(scene, theta_deg)
    sting_line = _line(sting[1:], scene.model.sting.diameter_mm, STING_COLOUR)
    tip_line = _line(sting[:2], scene.model.sting.tip_diameter_mm, STING_COLOUR)
    moving = [
        entity(
            "store",
            STORE_FRAME,
            time_ns,
            frame_locked=True,
            triangles=[extruded(store, _depth_mm(store), STORE_COLOUR)],
        ),
        entity("sting", STORE_FRAME, time_ns, frame_locked=True, lines=[tip_line, sting_line]),
        entity(
            "store commanded",
            COMMANDED_FRAME,
            time_ns,
            frame_locked=True,
            lines=[_line([tuple(p) for p in store], 1.0, COMMANDED_COLOUR, kind=1, pixels=2.0)],
        ),
    ]
    return {"deletions": [], "entities": [*fixed, *moving]}


def point_marker(point: dict[str, Any], time_ns: int) -> dict[str, Any]:
    """One foxglove.SceneUpdate for a /cts/point decision: a sphere at the measured P_M (the
    commanded one when nothing was measured) coloured by the verdict (green in tolerance,
    red outside, amber undecided, grey unmeasured or skipped), labelled `RUN/INDEX`. A later
    decision at the same point replaces it (one entity per point)."""
    measured = point.get("measured")
    where = measured if measured and measured.get("x_mm") is not None else point["commanded"]
    verdict = point.get("in_tolerance")
    if where.get("x_mm") is None or where.get("y_mm") is None:
        return {"deletions": [], "entities": []}  # nowhere to draw it
    colours = {None: NOT_MEASURED_COLOUR, True: IN_TOLERANCE_COLOUR, False: OUT_OF_TOLERANCE_COLOUR}
    rgba = colours.get(verdict, UNDECIDED_COLOUR)
    x, y = float(where["x_mm"]), float(where["y_mm"])
    d = _MARKER_DIAMETER_MM * _MM
    sphere = {
        "pose": {"position": _vec(x * _MM, y * _MM, 0.0), "orientation": _IDENTITY},
        "size": {"x": d, "y": d, "z": d},
        "color": _colour(rgba),
    }
    label = f"{point['run']}/{point['index']}"
    return {
        "deletions": [],
        "entities": [
            entity(
                f"point {point['run']} {point['index']}",
                MODEL_FRAME,
                time_ns,
                spheres=[sphere],
                texts=[_text(x, y + 4.0, label, rgba, font_px=11.0)],
            )
        ],
    }


_PATH_DOT_MM = 1.5


def trajectory_marker(
    run: str,
    index: int,
    evaluation: int,
    measured_mm: tuple[float, float],
    before_mm: tuple[float, float] | None,
    time_ns: int,
) -> dict[str, Any]:
    """One foxglove.SceneUpdate for a rig pose of a captive trajectory: the measured P_M as a
    small dot and the segment of the path from the pose before, one entity per pose, so
    that the trajectory so far builds up in the 3D view (each message stays small)."""
    x, y = measured_mm
    d = _PATH_DOT_MM * _MM
    sphere = {
        "pose": {"position": _vec(x * _MM, y * _MM, 0.0), "orientation": _IDENTITY},
        "size": {"x": d, "y": d, "z": d},
        "color": _colour(STORE_COLOUR),
    }
    lines = (
        []
        if before_mm is None
        else [_line([before_mm, measured_mm], 1.0, STORE_COLOUR, pixels=2.0)]
    )
    return {
        "deletions": [],
        "entities": [
            entity(
                f"trajectory {run} {index} {evaluation}",
                MODEL_FRAME,
                time_ns,
                spheres=[sphere],
                lines=lines,
            )
        ],
    }
