"""Backlash compensation: the last motion of every mover is in the approach direction."""

from hypothesis import given
from hypothesis import strategies as st

from campaign.approach import Approach, nut_target_mm, waypoint
from schemas.rig import load_rig

RIG = load_rig("ttp")
mm = st.floats(-90, 90)
movers = st.tuples(mm, mm, mm)


@given(movers, movers, st.sampled_from([1, -1]), st.booleans())
def test_every_axis_finishes_moving_in_the_approach_direction(start, target, direction, repeat):
    approach = Approach(direction)
    via = waypoint(approach, start, target, every_axis=repeat)
    last_leg_from = via if via is not None else start
    for s, t in zip(last_leg_from, target, strict=True):
        assert (t - s) * direction >= -1e-6  # never arrives moving the wrong way
    if via is not None:  # the waypoint only moves the axes that needed it
        for v, t in zip(via, target, strict=True):
            assert v == t or abs(v - (t - direction * 0.5)) < 1e-12


def test_off_goes_straight():
    assert waypoint(Approach(0), (0, 0, 0), (-5, -5, -5), every_axis=True) is None


def test_nut_leads_the_carriage_by_half_the_backlash():
    nut = nut_target_mm(Approach(1), RIG, (10.0, -5.0, 2.0))
    assert nut == (10.01, -4.99, 2.01)  # ttp backlash 0.02 mm on every axis
    nut = nut_target_mm(Approach(-1), RIG, (10.0, -5.0, 2.0))
    assert nut == (9.99, -5.01, 1.99)


def test_the_nut_never_leaves_the_stroke():
    top = RIG.axes.dx.stroke_mm.max
    nut = nut_target_mm(Approach(1), RIG, (top, 0.0, 0.0))
    assert nut[0] == top and nut[1] == 0.01
