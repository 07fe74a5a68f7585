"""Synchronised trapezoidal moves: limits respected, all movers arrive together."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cts_core.motion import move_time_s, sync_profile


def single_axis_time(d, v, a):
    d = abs(d)
    if d <= 1e-6:  # below a nanometre a mover counts as still
        return 0.0
    return 2 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a


moves = st.tuples(
    st.lists(st.floats(-300, 300), min_size=3, max_size=3),
    st.lists(st.floats(0.5, 20), min_size=3, max_size=3),
    st.lists(st.floats(1, 100), min_size=3, max_size=3),
)


@given(moves)
def test_profile_respects_every_movers_limits(move):
    delta, v, a = (np.array(x) for x in move)
    prof = sync_profile(delta, v, a)
    t = np.linspace(0, prof.duration_s, 2001)
    u = prof.progress(t)
    assert u[0] == 0.0 or prof.duration_s == 0.0
    assert u[-1] == pytest.approx(1.0)
    assert np.all(np.diff(u) >= -1e-12)  # never goes backwards
    speed = np.abs(delta)[None, :] * prof.rate(t)[:, None]
    assert np.all(speed <= v * (1 + 1e-9) + 1e-12)
    assert prof.u_accel * np.abs(delta) == pytest.approx(
        np.minimum(prof.u_accel * np.abs(delta), a)
    )
    # No mover could do its own part faster than the whole synchronised move.
    own = max(single_axis_time(d, vi, ai) for d, vi, ai in zip(delta, v, a, strict=True))
    assert prof.duration_s >= own - 1e-9


@given(moves)
def test_vectorised_time_matches_the_profile(move):
    delta, v, a = (np.array(x) for x in move)
    assert move_time_s(delta[None, :], v, a)[0] == pytest.approx(
        sync_profile(delta, v, a).duration_s, rel=1e-12, abs=1e-12
    )


def test_known_trapezoid_and_triangle():
    v, a = np.full(3, 5.0), np.full(3, 20.0)
    # 100 mm at 5 mm/s, 20 mm/s^2: 0.25 s ramps, 1.25 mm each: 100/5 + 5/20.
    assert sync_profile([100, 0, 0], v, a).duration_s == pytest.approx(20.25)
    # 1 mm never reaches 5 mm/s: 2 sqrt(1/20).
    assert sync_profile([1, 0.5, 0], v, a).duration_s == pytest.approx(2 * math.sqrt(1 / 20))
    assert sync_profile([0, 0, 0], v, a).duration_s == 0.0
    # The slower axis sets the pace for all.
    slow = sync_profile([100, 100, 0], np.array([5.0, 2.5, 5.0]), a)
    assert slow.duration_s == pytest.approx(100 / 2.5 + 2.5 / 20 * (100 / 100))


def test_path_is_a_straight_line_in_mover_space():
    start, end = np.array([0.0, 10.0, -5.0]), np.array([40.0, -20.0, 30.0])
    prof = sync_profile(end - start, np.full(3, 5.0), np.full(3, 20.0))
    u = prof.progress(np.linspace(0, prof.duration_s, 50))
    points = start + np.outer(u, end - start)
    # Every intermediate point is on the segment: the cross-ratio is the same for all axes.
    ratios = (points - start) / (end - start)
    assert np.allclose(ratios, ratios[:, :1])


@given(moves)
def test_scalar_move_time_equals_the_vectorised_one(move):
    from cts_core.motion import move_time_one_s

    delta, v, a = move
    assert move_time_one_s(tuple(delta), tuple(v), tuple(a)) == pytest.approx(
        move_time_s(np.array([delta]), np.array(v), np.array(a))[0], rel=1e-12, abs=1e-12
    )
