"""The named timeouts the campaign and the CLI share."""

import math

from drivers.timeouts import move_timeout_s


def test_move_timeout_is_twice_the_plan_plus_ten_seconds():
    assert move_timeout_s(0.0) == 10.0
    assert move_timeout_s(4.5) == 19.0
    assert all(move_timeout_s(t) > t for t in (0.0, 0.1, 1.0, 100.0, 1e4))
    assert math.isinf(move_timeout_s(math.inf))
