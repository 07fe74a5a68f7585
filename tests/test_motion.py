"""Synchronised trapezoidal moves: limits respected, all movers arrive together."""

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from cts_core.motion import STILL_MM, move_time_one_s, move_time_s, sync_profile


def single_axis_time(d, v, a):
    d = abs(d)
    if d <= 1e-6:  # below a nanometre a mover counts as still
        return 0.0
    return 2 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a


# A mover's part of a move: often none at all, sometimes below the nanometre
# under which it counts as still.
deltas = st.lists(
    st.one_of(st.just(0.0), st.floats(-1e-6, 1e-6), st.floats(-300, 300)),
    min_size=3,
    max_size=3,
)
speeds = st.lists(st.floats(0.5, 20), min_size=3, max_size=3)
accels = st.lists(st.floats(1, 100), min_size=3, max_size=3)
moves = st.tuples(deltas, speeds, accels)


@example(([0.0, 2.9108214552347206e-07, 5.806659089615638e-06], [1.0] * 3, [1.0, 1.0, 20.0]))
@given(moves)
def test_profile_respects_every_movers_limits(move):
    delta, v, a = (np.array(x) for x in move)
    prof = sync_profile(delta, v, a)
    t = np.linspace(0, prof.duration_s, 2001)
    u = prof.progress(t)
    assert u[0] == 0.0 or prof.duration_s == 0.0
    assert u[-1] == pytest.approx(1.0)
    assert np.all(np.diff(u) >= -1e-12)  # never goes backwards
    # The limits bind the movers that move: one below STILL_MM (a fraction of a nanometre,
    # never a commanded step) does not shape the profile, and its rate means nothing.
    moving = np.abs(delta) > STILL_MM
    speed = np.abs(delta)[None, :] * prof.rate(t)[:, None]
    assert np.all(speed[:, moving] <= v[moving] * (1 + 1e-9) + 1e-12)
    accel = prof.u_accel * np.abs(delta)
    assert accel[moving] == pytest.approx(np.minimum(accel, a)[moving])
    # No mover could do its own part faster than the whole synchronised move.
    own = max(single_axis_time(d, vi, ai) for d, vi, ai in zip(delta, v, a, strict=True))
    assert prof.duration_s >= own - 1e-9


@given(st.lists(deltas, min_size=1, max_size=8), speeds, accels)
def test_profile_vectorised_and_scalar_times_agree(batch, v, a):
    """The three ways to the duration of a move are one formula: they agree to rounding."""
    times = move_time_s(np.array(batch), np.array(v), np.array(a))
    assert times.shape == (len(batch),)
    for delta, t in zip(batch, times, strict=True):
        profile = sync_profile(np.array(delta), np.array(v), np.array(a))
        one = move_time_one_s(tuple(delta), tuple(v), tuple(a))
        assert isinstance(one, float)
        assert profile.duration_s == pytest.approx(t, rel=1e-12, abs=1e-12)
        assert one == pytest.approx(t, rel=1e-12, abs=1e-12)


@given(deltas, speeds, accels, st.lists(st.floats(-0.5, 1.5), min_size=1, max_size=20))
def test_progress_of_one_time_is_the_arrays_progress(delta, v, a, fractions):
    """The simulator's scalar path through the profile is the planner's array path."""
    profile = sync_profile(np.array(delta), np.array(v), np.array(a))
    times = [f * profile.duration_s for f in fractions]
    along = profile.progress(np.array(times))
    for t, u in zip(times, along, strict=True):
        one = profile.progress(t)
        assert isinstance(one, float)
        assert one == pytest.approx(float(u), rel=0, abs=1e-15)
        assert 0.0 <= one <= 1.0


def driven_move_time(delta, v, a, steps=4000):
    """How long the movers take along the line when driven step by step, as hard as each
    mover's own limits allow: a numerical integration that knows no trapezoid formula.

    Every step raises the common progress rate as far as every mover allows, in its own
    millimetres: its speed limit, its acceleration limit over the step, and the speed
    from which it can still stop, at its acceleration limit, within its own travel left.
    """
    moving = [(abs(d), vi, ai) for d, vi, ai in zip(delta, v, a, strict=True) if abs(d) > 1e-6]
    if not moving:
        return 0.0
    # The step: from an upper bound of the time, each mover alone and one after the other.
    dt = sum(single_axis_time(d, vi, ai) for d, vi, ai in moving) / steps
    u = rate = t = 0.0
    while True:
        left = 1.0 - u - 0.5 * rate * dt  # share of the move left after half of this step
        caps = []
        for d, vi, ai in moving:
            # Mover speed d r must stop within d (left - r dt / 2): (d r)^2 / (2 a) <= that.
            k = ai / d
            stop = k * (math.sqrt(0.25 * dt * dt + 2.0 * max(left, 0.0) / k) - 0.5 * dt)
            caps.append(min(vi / d, rate + k * dt, stop))
        new_rate = max(min(caps), 0.0)
        step = 0.5 * (rate + new_rate) * dt
        if u + step >= 1.0 or new_rate == 0.0:  # the last step, in part
            return t + (dt * (1.0 - u) / step if step > 0.0 else 0.0)
        u, rate, t = u + step, new_rate, t + dt


@given(moves)
def test_move_time_matches_a_numerical_drive_of_each_mover(move):
    delta, v, a = move
    expected = driven_move_time(delta, v, a)
    got = move_time_one_s(tuple(delta), tuple(v), tuple(a))
    # The drive's error is below a step or two (of 4000).
    assert got == pytest.approx(expected, rel=2e-3, abs=1e-12)


def test_profile_of_a_triangle_has_no_cruise():
    prof = sync_profile([1.0, 0.5, 0.0], [5.0, 5.0, 5.0], [20.0, 20.0, 20.0])
    assert prof.t_cruise_s == 0.0
    assert prof.u_speed == pytest.approx(math.sqrt(20.0))


def test_known_trapezoid_and_triangle():
    v, a = np.full(3, 5.0), np.full(3, 20.0)
    # 100 mm at 5 mm/s, 20 mm/s^2: 0.25 s ramps, 1.25 mm each: 100/5 + 5/20.
    assert sync_profile([100, 0, 0], v, a).duration_s == pytest.approx(20.25)
    # 1 mm never reaches 5 mm/s: 2 sqrt(1/20).
    assert sync_profile([1, 0.5, 0], v, a).duration_s == pytest.approx(2 * math.sqrt(1 / 20))
    assert sync_profile([0, 0, 0], v, a).duration_s == 0.0
    assert move_time_one_s((0.0, 0.0, 0.0), (5.0, 5.0, 5.0), (20.0, 20.0, 20.0)) == 0.0
    assert move_time_s(np.zeros((2, 3)), v, a).tolist() == [0.0, 0.0]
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
