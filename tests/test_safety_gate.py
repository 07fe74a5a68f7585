"""The runtime gate: the same envelope as the plan, from wherever the movers really are."""

import numpy as np
import pytest

from cts_core import inverse
from cts_core.gate import check_move
from schemas.rig import load_rig

RIG = load_rig("ttp")


def movers(x, y, alpha, theta=0.0):
    m = inverse(float(x), float(y), float(alpha), float(theta))
    return (m.dx_mm, m.dyf_mm, m.dym_mm)


def test_clear_move_passes_with_its_clearance():
    check = check_move(RIG, RIG.park_mm, movers(30, -20, 0), 0.0)
    assert check.ok and check.reason == ""
    assert check.min_clearance_mm > RIG.collision.margin_mm


def test_two_clear_ends_joined_through_the_pylon_are_refused():
    start, end = movers(-40, -5, 0), movers(120, 10, 0)
    assert check_move(RIG, RIG.park_mm, start, 0.0).ok
    check = check_move(RIG, start, end, 0.0)
    assert not check.ok
    assert "parent pylon" in check.reason and check.min_clearance_mm < 3.0


def test_target_outside_the_strokes_is_refused_before_any_geometry():
    check = check_move(RIG, RIG.park_mm, (400.0, 0.0, 0.0), 0.0)
    assert not check.ok and check.reason.startswith("move target refused: dx_mm=400.000")


def test_a_rig_without_an_envelope_moves_nothing():
    from dataclasses import replace

    bare = replace(RIG, collision=None)
    check = check_move(bare, RIG.park_mm, movers(30, -20, 0), 0.0)
    assert not check.ok and "no collision section" in check.reason


@pytest.mark.parametrize("theta", [0.0, 6.0, -6.0])
def test_park_is_clear_at_every_theta(theta):
    nearby = tuple(np.array(RIG.park_mm) + np.array([0.0, -1.0, -1.0]))
    assert check_move(RIG, RIG.park_mm, nearby, theta).ok
