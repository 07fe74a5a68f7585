"""Pose clearance on hand-built geometry where the answer is known, and on the ttp rig."""

import math

import numpy as np
import pytest
from collision_scenes import movers, scene, square
from hypothesis import given
from hypothesis import strategies as st

from cts_core.clearance import pose_clearance
from cts_core.scene import scene_for
from cts_core.shapes import BodyOfRevolution
from schemas.rig import load_rig

RIG = load_rig("ttp")
TTP = scene_for(RIG)


def test_touching_the_lower_wall_by_a_tenth_is_refused_and_named():
    # The box store's underside is at y = -10 at the origin; the wall 0.1 mm below.
    sc = scene(floor_y_mm=-10.1)
    pc = pose_clearance(sc, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] == pytest.approx(0.1, abs=1e-9)
    assert not pc.safe[0]
    assert pc.nearest(0) == "store / lower wall"
    assert pc.y_mm[0] == pytest.approx(-10.0)
    assert "within 0.10 mm of lower wall" in pc.reason(0)


def test_overlap_with_the_lower_wall_says_collides_and_where():
    sc = scene(floor_y_mm=-5.0)
    pc = pose_clearance(sc, 30.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] == pytest.approx(-5.0)
    assert pc.reason(0).startswith("store collides with lower wall at x=")


def test_clear_by_more_than_the_margin_is_safe():
    sc = scene(floor_y_mm=-13.5)
    pc = pose_clearance(sc, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] == pytest.approx(3.5)
    assert pc.safe[0] and pc.reason(0) == ""


def test_parent_polygon_distance_is_exact():
    # Square 7 mm above the box store's top edge, over its middle.
    sc = scene(parent=[square(-50.0, 17.0, 20.0)])
    pc = pose_clearance(sc, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] == pytest.approx(7.0)
    assert pc.nearest(0) == "store / parent 0"


def test_store_inside_a_parent_body_is_a_collision():
    sc = scene(parent=[square(-300.0, -100.0, 400.0)])
    pc = pose_clearance(sc, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] < 0
    assert not pc.safe[0]


def test_crossing_without_a_vertex_inside_is_a_collision():
    # A tall thin bar through the middle of the box store: no vertex of either
    # lies inside the other, only the edges cross.
    bar = ((-45.0, -40.0), (-40.0, -40.0), (-40.0, 40.0), (-45.0, 40.0))
    from cts_core.shapes import PolygonOutline

    sc = scene(parent=[PolygonOutline(bar)])
    pc = pose_clearance(sc, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] <= 0
    assert pc.nearest(0) == "store / parent 0"


def test_alpha_turns_the_nose_into_the_lower_wall():
    store = BodyOfRevolution(nose_x_mm=-120, length_mm=150, nose_length_mm=45, diameter_mm=20)
    sc = scene(floor_y_mm=-30.0, store=store)
    alphas = np.array([0.0, -4.0, -8.0, -12.0])
    q = movers(np.zeros(4), np.zeros(4), alphas)
    pc = pose_clearance(sc, q[:, 0], q[:, 1], q[:, 2], 0.0)
    assert pc.safe[0] and not pc.safe[-1]
    assert np.all(np.diff(pc.clearance_mm) < 0)  # nose down: ever closer
    assert pc.nearest(3) in ("store nose / lower wall", "store body / lower wall")
    assert pc.x_mm[3] < -60  # the front of the store, not the base


def test_alpha_nose_up_turns_the_nose_into_a_body_above():
    # Nose up at a fixed P_M lowers P2 and the sting: keep the floor far away.
    store = BodyOfRevolution(nose_x_mm=-120, length_mm=150, nose_length_mm=45, diameter_mm=20)
    sc = scene(floor_y_mm=-200.0, store=store, parent=[square(-130.0, 16.0, 30.0)])
    q = movers([0.0, 12.0], [0.0, 0.0], [0.0, 12.0])
    pc = pose_clearance(sc, q[:, 0], q[:, 1], q[:, 2], 0.0)
    assert pc.clearance_mm[0] > 8.0
    assert pc.safe[0] and not pc.safe[1]
    assert pc.nearest(1) == "store nose / parent 0"


def test_ttp_defaults_at_the_origin_are_clear_with_margin():
    pc = pose_clearance(TTP, 0.0, 0.0, 0.0, 0.0)
    assert pc.clearance_mm[0] >= TTP.margin_mm
    assert pc.clearance_mm[0] == pytest.approx(6.0 - TTP.store.tolerance_mm)
    assert pc.nearest(0) == "store body / parent pylon"


def test_ttp_large_excursions_hit_something():
    # Far down with the nose down: the lower wall; far up: the parent.
    q = movers([100.0, 50.0], [-110.0, 25.0], [-10.0, 0.0])
    pc = pose_clearance(TTP, q[:, 0], q[:, 1], q[:, 2], 0.0)
    assert not pc.safe.any()
    assert "lower wall" in pc.nearest(0)
    assert "parent" in pc.nearest(1)


def test_vectorised_equals_scalar():
    rng = np.random.default_rng(3)
    n = 200
    q = movers(rng.uniform(0, 250, n), rng.uniform(-120, 40, n), rng.uniform(-10, 10, n))
    many = pose_clearance(TTP, q[:, 0], q[:, 1], q[:, 2], 0.0)
    for i in range(0, n, 7):
        one = pose_clearance(TTP, float(q[i, 0]), float(q[i, 1]), float(q[i, 2]), 0.0)
        assert one.clearance_mm[0] == many.clearance_mm[i]
        assert one.nearest(0) == many.nearest(i)


def _point_segment_distance(p, a, b):
    """Distance from points p to segments a-b (broadcast over leading axes)."""
    ab = b - a
    denom = np.sum(ab * ab, axis=-1)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.where(denom > 0.0, denom, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1)


def _segment_distance(a, b, c, d):
    """Distance between segments a-b and c-d (broadcast).

    In the plane two segments that do not cross are nearest at an end point of
    one of them, so the minimum of four point-to-segment distances is exact.
    """

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    four = np.minimum(
        np.minimum(_point_segment_distance(a, c, d), _point_segment_distance(b, c, d)),
        np.minimum(_point_segment_distance(c, a, b), _point_segment_distance(d, a, b)),
    )
    crosses = (cross(b - a, c - a) * cross(b - a, d - a) < 0.0) & (
        cross(d - c, a - c) * cross(d - c, b - c) < 0.0
    )
    return np.where(crosses, 0.0, four)


def _reference(sc, q, theta):
    """All pairs, no culling, from plain segment distances (independent of the kernels)."""
    from cts_core.clearance import store_vertices
    from cts_core.kinematics import nodes
    from cts_core.shapes import points_in_polygon

    n = nodes(*q, theta)
    pm = np.array([n.pm_x_mm, n.pm_y_mm])
    moving = [
        (np.array([[n.p1_x_mm, n.p1_y_mm], [n.p2_x_mm, n.p2_y_mm]]), sc.sting_radius_mm, False),
        (np.array([[n.p2_x_mm, n.p2_y_mm], pm]), sc.tip_radius_mm, False),
        (store_vertices(sc, pm[None], np.array([n.alpha_deg]))[0], sc.store.tolerance_mm, True),
    ]
    best = math.inf
    for pts, r, closed in moving:
        best = min(best, pts[:, 1].min() - sc.floor_y_mm - r)
        a = pts if closed else pts[:1]
        b = np.roll(pts, -1, axis=0) if closed else pts[1:]
        for part in sc.fixed:
            fa, fb = part.edges_mm
            d = _segment_distance(a[:, None], b[:, None], fa[None], fb[None]).min()
            inside = points_in_polygon(pts, part.vertices_mm).any()
            if closed:
                inside |= bool(points_in_polygon(part.vertices_mm[:1], pts)[0])
            best = min(best, (-d if inside else d) - r - part.tolerance_mm)
    return best


@given(
    x=st.floats(0, 250),
    y=st.floats(-120, 60),
    alpha=st.floats(-12, 12),
    theta=st.sampled_from([-10.0, 0.0, 5.0]),
)
def test_culled_clearance_equals_the_all_pairs_reference(x, y, alpha, theta):
    q = movers(x, y, alpha, theta)[0]
    got = pose_clearance(TTP, *q, theta).clearance_mm[0]
    want = _reference(TTP, q, theta)
    if want > 0:  # inside an overlap only the sign is defined
        assert got == pytest.approx(want, abs=1e-9)
    else:
        assert got <= 1e-9


@given(shift=st.floats(-200, 200), x=st.floats(0, 200), y=st.floats(-80, 20))
def test_translating_the_scene_and_the_x_mover_together_changes_nothing(shift, x, y):
    parent = [square(-60.0, 20.0, 30.0)]
    moved = [square(-60.0 + shift, 20.0, 30.0)]
    q = movers(x, y, 3.0)[0]
    a = pose_clearance(scene(floor_y_mm=-100.0, parent=parent), *q, 0.0)
    b = pose_clearance(
        scene(floor_y_mm=-100.0, parent=moved, shift_x_mm=shift), q[0] + shift, q[1], q[2], 0.0
    )
    assert b.clearance_mm[0] == pytest.approx(a.clearance_mm[0], abs=1e-7)
    assert b.nearest(0) == a.nearest(0)


def test_rig_without_a_collision_section_refuses_to_plan():
    from dataclasses import replace

    from cts_core.errors import CtsCoreError

    with pytest.raises(CtsCoreError, match="no collision section"):
        scene_for(replace(RIG, collision=None))
