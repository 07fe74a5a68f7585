"""Backlash compensation: the last motion of every mover is in the approach direction."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from campaign.planning.approach import (
    Approach,
    direction_note,
    directions,
    nut_targets_mm,
    waypoints,
)
from schemas.rig import load_rig

RIG = load_rig("ttp")
mm = st.floats(-90, 90)
movers = st.tuples(mm, mm, mm)


def _waypoint(approach, start, target, again):
    via, needed = waypoints(approach, np.array([start]), np.array([target]), np.array([again]))
    return tuple(via[0]) if needed[0] else None


@given(movers, movers, st.sampled_from([1, -1]), st.booleans())
def test_every_axis_finishes_moving_in_the_approach_direction(start, target, direction, repeat):
    approach = Approach(direction)
    via = _waypoint(approach, start, target, repeat)
    last_leg_from = via if via is not None else start
    for s, t in zip(last_leg_from, target, strict=True):
        assert (t - s) * direction >= -1e-6  # never arrives moving the wrong way
    if via is not None:  # the waypoint only moves the axes that needed it
        for v, t in zip(via, target, strict=True):
            assert v == t or abs(v - (t - direction * 0.5)) < 1e-12
    if repeat:  # a repeated attempt backs every mover off
        assert via is not None and all(
            abs(v - (t - direction * 0.5)) < 1e-12 for v, t in zip(via, target, strict=True)
        )


def test_off_goes_straight():
    assert _waypoint(Approach(0), (0, 0, 0), (-5, -5, -5), True) is None


def test_nut_leads_the_carriage_by_half_the_backlash():
    nut = nut_targets_mm(Approach(1), RIG, np.array([(10.0, -5.0, 2.0)]))[0]
    assert np.allclose(nut, (10.01, -4.99, 2.01), atol=1e-12)  # ttp backlash 0.02 mm
    nut = nut_targets_mm(Approach(-1), RIG, np.array([(10.0, -5.0, 2.0)]))[0]
    assert np.allclose(nut, (9.99, -5.01, 1.99), atol=1e-12)


def test_the_nut_never_leaves_the_stroke():
    top = RIG.axes.dx.stroke_mm.max
    nut = nut_targets_mm(Approach(1), RIG, np.array([(top, 0.0, 0.0)]))[0]
    assert nut[0] == top and abs(nut[1] - 0.01) < 1e-12


# A target anywhere in the Y strokes, the ends included.
stroke = st.floats(-100, 100)


@given(st.tuples(st.floats(-50, 300), stroke, stroke), st.sampled_from([1, -1]), st.booleans())
def test_each_mover_approaches_from_the_written_side_unless_it_has_no_room(target, d, again):
    approach = Approach(d)
    side = directions(approach, RIG, np.array([target]))[0]
    lows = [a.stroke_mm.min for a in RIG.axes]
    highs = [a.stroke_mm.max for a in RIG.axes]
    for t, s, lo, hi in zip(target, side, lows, highs, strict=True):
        written_room = lo <= t - d * 0.5 <= hi
        assert s == (d if written_room else -d)  # the other side has room: strokes > 1 mm
        assert lo <= t - s * 0.5 <= hi  # the waypoint on the side taken is inside the stroke
    # The waypoint and the nut follow the side taken, and never leave the stroke.
    via, _ = waypoints(
        approach, np.array([target]) + 1.0, np.array([target]), np.array([again]), side[None, :]
    )
    nut = nut_targets_mm(approach, RIG, np.array([target]), side[None, :])[0]
    for v, n, t, s, lo, hi in zip(via[0], nut, target, side, lows, highs, strict=True):
        assert lo <= v <= hi and lo <= n <= hi
        assert v == t or abs(v - (t - s * 0.5)) < 1e-12


def test_a_target_at_the_lower_stroke_end_is_approached_from_above():
    side = directions(Approach(1), RIG, np.array([(0.0, -100.0, -100.0)]))[0]
    assert list(side) == [1, -1, -1]
    assert direction_note(Approach(1), (1, -1, -1)).startswith(
        "dyf, dym approached moving negative: no room for the 0.5 mm approach below"
    )
    assert direction_note(Approach(1), (1, 1, 1)) == ""
    assert list(directions(Approach(0), RIG, np.array([(0.0, -100.0, -100.0)]))[0]) == [0, 0, 0]
