"""Backlash compensation: the last motion of every mover is in the approach direction."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from campaign.planning.approach import Approach, nut_targets_mm, waypoints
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
