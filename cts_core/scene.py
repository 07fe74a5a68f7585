"""The collision scene: what moves, what is fixed, and the margin between them.

`CollisionModel` is the rig file's `collision:` section as a value (carried
by `Rig.collision`). `build_scene` compiles it into a `Scene`: numpy arrays
ready for the vectorised checks in `cts_core.clearance`.

Frames: everything fixed is in the model frame (origin at P_M with all
torpedoes at zero and theta = 0, X downstream, Y up, mm). The store outline
is in the store's body frame: origin at P_M, x along the sting tip pointing
downstream (from P_M towards P2), so the nose lies at negative x. A pose with
angle of attack alpha turns the body frame by -alpha (nose up for alpha > 0,
as in the kinematics: the tip direction from P2 to P_M is (-cos a, sin a)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Protocol

from .errors import CtsCoreError
from .geometry import CtsGeometry
from .shapes import Outline, PolygonOutline, Shape, outline_of

if TYPE_CHECKING:
    import numpy as np

    from .kinematics import FloatArray, IntArray
else:
    from .lazy_numpy import np

# The upper wall is a plate along the whole tunnel but for the access hole;
# "the whole tunnel" is this far up- and downstream of the section. The lower
# wall is a half-plane, so nothing can hide below it.
_FAR_MM = 10_000.0


@dataclass(frozen=True)
class SectionWalls:
    """The test section in the pitch plane: lower and upper wall, its length for drawing."""

    floor_y_mm: float
    height_mm: float
    upstream_x_mm: float
    length_mm: float
    upper_wall_thickness_mm: float

    def __post_init__(self) -> None:
        _finite(self, "floor_y_mm", "upstream_x_mm")
        _positive(self, "height_mm", "length_mm", "upper_wall_thickness_mm")

    @property
    def ceiling_y_mm(self) -> float:
        return self.floor_y_mm + self.height_mm

    @property
    def downstream_x_mm(self) -> float:
        return self.upstream_x_mm + self.length_mm


@dataclass(frozen=True)
class AccessHole:
    """The slot in the upper wall through which the sting enters, from x_min_mm to x_max_mm."""

    x_min_mm: float
    x_max_mm: float

    def __post_init__(self) -> None:
        _finite(self, "x_min_mm", "x_max_mm")
        if not self.x_min_mm < self.x_max_mm:
            raise ValueError("access hole: x_min_mm must be below x_max_mm")


@dataclass(frozen=True)
class StingShape:
    """Diameters of the sting's two parts: P1-P2 and the tip P2-P_M."""

    diameter_mm: float
    tip_diameter_mm: float

    def __post_init__(self) -> None:
        _positive(self, "diameter_mm", "tip_diameter_mm")


@dataclass(frozen=True)
class FixedBody:
    """A named outline fixed in the model frame (parent fuselage, pylon)."""

    name: str
    shape: Shape


@dataclass(frozen=True)
class CollisionModel:
    """Everything the envelope needs, as the rig file gives it."""

    margin_mm: float
    section: SectionWalls
    access_hole: AccessHole
    sting: StingShape
    store: Shape
    parent: tuple[FixedBody, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin_mm) and self.margin_mm >= 0):
            raise ValueError("collision: margin_mm must be a finite number >= 0")
        names = [body.name for body in self.parent]
        if len(set(names)) != len(names):
            raise ValueError("collision: parent body names must be unique")


def _finite(obj: object, *names: str) -> None:
    for name in names:
        if not math.isfinite(getattr(obj, name)):
            raise ValueError(f"{name} must be finite")


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite length, got {value!r}")


@dataclass(frozen=True, eq=False)
class CodedOutline:
    """An outline with its edge and vertex names as codes into `Scene.names`."""

    vertices_mm: FloatArray  # (K, 2)
    edge_codes: IntArray  # (K,) edge i runs from vertex i to vertex i + 1
    vertex_codes: IntArray  # (K,)
    tolerance_mm: float

    @property
    def edges_mm(self) -> tuple[FloatArray, FloatArray]:
        return self.vertices_mm, np.roll(self.vertices_mm, -1, axis=0)


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled collision scene for one rig.

    Moving: the store outline (body frame) and the sting's two capsules.
    Fixed: the lower wall (the half-plane y <= floor_y_mm), the upper-wall
    plates either side of the access hole (their end faces are the hole's
    edges), and the parent bodies. `names[code]` names a part of a part.
    """

    geometry: CtsGeometry
    model: CollisionModel
    names: tuple[str, ...]
    store: CodedOutline
    fixed: tuple[CodedOutline, ...]

    @property
    def margin_mm(self) -> float:
        return self.model.margin_mm

    @property
    def floor_y_mm(self) -> float:
        return self.model.section.floor_y_mm

    @property
    def sting_radius_mm(self) -> float:
        return self.model.sting.diameter_mm / 2.0

    @property
    def tip_radius_mm(self) -> float:
        return self.model.sting.tip_diameter_mm / 2.0

    def code(self, name: str) -> int:
        return self.names.index(name)

    @cached_property
    def store_hull_axis_mm(self) -> FloatArray:
        """Axis (2, 2) of a capsule that holds the store: body-frame end points."""
        v = self.store.vertices_mm
        y = 0.5 * (v[:, 1].min() + v[:, 1].max())
        return np.array([(v[:, 0].min(), y), (v[:, 0].max(), y)])

    @cached_property
    def store_hull_radius_mm(self) -> float:
        """Radius of that capsule, chord tolerance included."""
        a, b = self.store_hull_axis_mm
        v = self.store.vertices_mm
        t = np.clip((v[:, 0] - a[0]) / max(b[0] - a[0], 1e-12), 0.0, 1.0)
        d = np.hypot(v[:, 0] - (a[0] + t * (b[0] - a[0])), v[:, 1] - a[1])
        return float(d.max()) + self.store.tolerance_mm


def _plate(x0: float, x1: float, y0: float, y1: float, edges: tuple[str, str, str, str]) -> Outline:
    # Edges in order: bottom, downstream end, top, upstream end.
    v = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=np.float64)
    return Outline(v, edges, (edges[3], edges[1], edges[1], edges[3]), 0.0)


def upper_wall_outlines(model: CollisionModel) -> tuple[Outline, Outline]:
    """The two plates of the upper wall either side of the access hole."""
    s, hole = model.section, model.access_hole
    y0, y1 = s.ceiling_y_mm, s.ceiling_y_mm + s.upper_wall_thickness_mm
    wall = "upper wall"
    up = _plate(
        s.upstream_x_mm - _FAR_MM,
        hole.x_min_mm,
        y0,
        y1,
        (wall, "access hole upstream edge", wall, wall),
    )
    down = _plate(
        hole.x_max_mm,
        s.downstream_x_mm + _FAR_MM,
        y0,
        y1,
        (wall, wall, wall, "access hole downstream edge"),
    )
    return up, down


MOVING_STING = "sting"
MOVING_TIP = "sting tip"
LOWER_WALL = "lower wall"


@lru_cache(maxsize=16)  # a scene is immutable: every check of one rig shares it
def build_scene(model: CollisionModel, geometry: CtsGeometry) -> Scene:
    """Compile a collision model for the checks."""
    names: list[str] = [MOVING_STING, MOVING_TIP, LOWER_WALL]

    def coded(outline: Outline, rename: Callable[[str], str]) -> CodedOutline:
        def codes(regions: tuple[str, ...]) -> IntArray:
            out = []
            for region in regions:
                name = rename(region)
                if name not in names:
                    names.append(name)
                out.append(names.index(name))
            return np.asarray(out, dtype=np.int64)

        return CodedOutline(
            outline.vertices_mm,
            codes(outline.edge_regions),
            codes(outline.vertex_regions),
            outline.tolerance_mm,
        )

    plain_store = isinstance(model.store, PolygonOutline)
    store = coded(
        outline_of(model.store, nose_segments=6), lambda r: "store" if plain_store else f"store {r}"
    )
    fixed = [coded(o, lambda r: r) for o in upper_wall_outlines(model)]
    for body in model.parent:

        def whole_body(_region: str, name: str = body.name) -> str:  # one name for every part
            return name

        fixed.append(coded(outline_of(body.shape, nose_segments=6), whole_body))
    return Scene(geometry, model, tuple(names), store, tuple(fixed))


class _RigLike(Protocol):
    """What `scene_for` reads of a `cts_core.rig.Rig` (which imports this module)."""

    @property
    def name(self) -> str: ...
    @property
    def geometry(self) -> CtsGeometry: ...
    @property
    def collision(self) -> CollisionModel | None: ...


def scene_for(rig: _RigLike) -> Scene:
    """The scene of a rig; refuses a rig without a `collision:` section.

    Without an envelope no move can be checked, so nothing may move: the
    planner and the runner call this and stop on the error.
    """
    if rig.collision is None:
        raise CtsCoreError(
            f"rig {rig.name!r} has no collision section: no move can be checked, "
            "so none is allowed (docs/collision.md)"
        )
    return build_scene(rig.collision, rig.geometry)
