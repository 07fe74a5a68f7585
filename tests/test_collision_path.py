"""Path clearance: whole moves in mover space, the speed bound, detours."""

import numpy as np
import pytest
from collision_scenes import movers, scene, square
from hypothesis import given
from hypothesis import strategies as st

from cts_core.clearance import pose_clearance, store_vertices
from cts_core.detour import find_detour
from cts_core.kinematics import nodes
from cts_core.paths import (
    END_UNSAFE,
    PATH_UNSAFE,
    SAFE,
    START_UNSAFE,
    path_clearance,
    speed_bound_mm,
)
from cts_core.scene import scene_for
from schemas.rig import load_rig

RIG = load_rig("ttp")
TTP = scene_for(RIG)
# Box store [-100, 20] x [-10, 10] at P_M; a square whose corner the straight
# path from (x 0, y -40) to (x 60, y 0) cuts: at alpha 0 the kinematics is
# linear in the movers, so the store's path is a straight line too.
CORNER = scene(parent=[square(-88.0, -12.0, 20.0)])
A = movers(0.0, -40.0, 0.0)[0]
B = movers(60.0, 0.0, 0.0)[0]


def test_both_ends_clear_but_the_path_cuts_the_corner():
    ends = pose_clearance(CORNER, np.array([A[0], B[0]]), [A[1], B[1]], [A[2], B[2]], 0.0)
    assert ends.safe.all()
    assert ends.clearance_mm.min() >= 17.9
    pc = path_clearance(CORNER, A, B, 0.0)
    assert pc.status[0] == PATH_UNSAFE
    assert pc.min_clearance_mm[0] <= 0
    assert pc.reason(0).startswith("path hits parent 0: store at x=")
    assert 0.3 < pc.worst_u[0] < 0.7


def test_the_reverse_move_is_caught_too():
    pc = path_clearance(CORNER, B, A, 0.0)
    assert pc.status[0] == PATH_UNSAFE


def test_a_path_beside_the_corner_is_proven_clear():
    sc = scene(parent=[square(-88.0, 20.0, 20.0)])  # the square 32 mm higher
    pc = path_clearance(sc, A, B, 0.0)
    assert pc.status[0] == SAFE
    assert pc.proven_clearance_mm[0] >= sc.margin_mm
    assert pc.proven_clearance_mm[0] <= pc.min_clearance_mm[0]
    assert pc.min_clearance_mm[0] - pc.proven_clearance_mm[0] <= 1.0 + 1e-9


def test_unsafe_end_points_are_named():
    sc = scene(floor_y_mm=-45.0)
    pc = path_clearance(sc, np.vstack((A, B)), np.vstack((B, A)), 0.0)
    assert list(pc.status) == [START_UNSAFE, END_UNSAFE]
    assert pc.reason(0).startswith("start point: store")
    assert pc.reason(1).startswith("end point: store")


def test_the_moves_of_a_plan_are_checked_in_one_call():
    home = movers(0.0, -60.0, 0.0)[0]
    starts, ends = np.vstack((home, A, B)), np.vstack((A, B, home))
    # Home -> A (straight up, below the square) is clear; A -> B cuts the corner.
    pc = path_clearance(CORNER, starts, ends, 0.0)
    assert list(pc.status[:2]) == [SAFE, PATH_UNSAFE]


def _max_travel(start, end, theta, n=2001):
    """Largest distance any vertex of a moving part travels per unit of u, densely sampled."""
    u = np.linspace(0.0, 1.0, n)
    q = start + u[:, None] * (end - start)
    nd = nodes(q[:, 0], q[:, 1], q[:, 2], theta)
    pm = np.column_stack((nd.pm_x_mm, nd.pm_y_mm))
    pts = np.concatenate(
        (
            np.column_stack((nd.p1_x_mm, nd.p1_y_mm))[:, None],
            np.column_stack((nd.p2_x_mm, nd.p2_y_mm))[:, None],
            pm[:, None],
            store_vertices(TTP, pm, nd.alpha_deg),
        ),
        axis=1,
    )
    return (np.linalg.norm(np.diff(pts, axis=0), axis=-1) / np.diff(u)[:, None]).max()


@given(
    a=st.tuples(st.floats(0, 300), st.floats(-100, 100), st.floats(-50, 50)),
    b=st.tuples(st.floats(0, 300), st.floats(-100, 100), st.floats(-50, 50)),
    theta=st.sampled_from([-15.0, 0.0, 7.5]),
)
def test_the_speed_bound_holds_along_any_move(a, b, theta):
    start = np.array([a[0], a[1], a[1] + a[2]])
    end = np.array([b[0], b[1], b[1] + b[2]])
    bound = speed_bound_mm(TTP, start[None], end[None], np.array([theta]))[0]
    assert _max_travel(start, end, theta) <= bound + 1e-6


@given(
    x=st.floats(0, 150),
    y=st.floats(-80, -10),
    alpha=st.floats(-5, 5),
    dx=st.floats(-60, 60),
    dy=st.floats(-40, 40),
    da=st.floats(-6, 6),
)
def test_a_move_proven_clear_is_clear_at_every_dense_sample(x, y, alpha, dx, dy, da):
    q = movers([x, x + dx], [y, y + dy], [alpha, alpha + da])
    pc = path_clearance(TTP, q[0], q[1], 0.0)
    u = np.linspace(0.0, 1.0, 501)
    dense = q[0] + u[:, None] * (q[1] - q[0])
    c = pose_clearance(TTP, dense[:, 0], dense[:, 1], dense[:, 2], 0.0).clearance_mm
    if pc.status[0] == SAFE:
        assert c.min() >= pc.proven_clearance_mm[0] - 1e-9
        assert c.min() >= TTP.margin_mm
    if c.min() < TTP.margin_mm:
        assert pc.status[0] != SAFE


def test_vectorised_paths_equal_one_at_a_time():
    rng = np.random.default_rng(5)
    n = 40
    q = movers(rng.uniform(0, 150, n), rng.uniform(-90, 10, n), rng.uniform(-6, 6, n))
    # Home -> q[0] -> ... -> q[-1] -> home.
    home = np.zeros((1, 3))
    starts, ends = np.vstack((home, q)), np.vstack((q, home))
    many = path_clearance(TTP, starts, ends, 0.0)
    for i in range(0, len(starts), 5):
        one = path_clearance(TTP, starts[i], ends[i], 0.0)
        assert one.status[0] == many.status[i]
        assert one.min_clearance_mm[0] == pytest.approx(many.min_clearance_mm[i])


def test_detour_round_the_corner_is_proposed_not_taken():
    d = find_detour(CORNER, RIG.workspace, A, B, 0.0)
    assert d.kind == "detour"
    assert d.legs[0].safe[0] and d.legs[1].safe[0]
    assert d.min_clearance_mm >= CORNER.margin_mm
    assert "proposed detour through" in d.reason
    assert d.reason.startswith("path hits parent 0")
    via = pose_clearance(CORNER, *d.via_mm, 0.0)
    assert via.safe[0]


def test_no_detour_for_a_safe_move_and_none_for_an_unsafe_end():
    sc = scene(parent=[square(-88.0, 20.0, 20.0)])
    assert find_detour(sc, RIG.workspace, A, B, 0.0).kind == "direct"
    bad = scene(floor_y_mm=-45.0)
    d = find_detour(bad, RIG.workspace, A, B, 0.0)
    assert d.kind == "none"
    assert "no safe detour" in d.reason
