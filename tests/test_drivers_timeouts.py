"""The named timeouts the campaign and the CLI share."""

import math

from drivers.timeouts import HOME_TIMEOUT_S, move_timeout_s


def test_home_timeout_is_far_beyond_referencing_yet_bounded():
    assert 10.0 < HOME_TIMEOUT_S <= 300.0


def test_move_timeout_is_twice_the_plan_plus_ten_seconds():
    assert move_timeout_s(0.0) == 10.0
    assert move_timeout_s(4.5) == 19.0
    assert all(move_timeout_s(t) > t for t in (0.0, 0.1, 1.0, 100.0, 1e4))
    assert math.isinf(move_timeout_s(math.inf))
