"""Every workspace refusal, by name, and the step rounding figures."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cts_core import LimitError, check_movers, forward, solve_movers, solve_pose
from cts_core.steps import achieved_pose, mm_to_steps, rounding_bound, steps_to_mm, to_steps
from schemas.rig import load_rig

RIG = load_rig("ttp")
WS = RIG.workspace


def limit_of(dx, dyf, dym, theta):
    refusal = check_movers(WS, dx, dyf, dym, theta)[0]
    return None if refusal is None else refusal.limit


def test_inside_the_workspace_is_accepted():
    assert limit_of(150.0, 10.0, 20.0, 0.0) is None


@pytest.mark.parametrize(
    ("movers", "limit", "text"),
    [
        ((300.01, 0, 0, 0), "dx_stroke", "X mover stroke [-50, 300]"),
        ((-50.01, 0, 0, 0), "dx_stroke", "dx_mm=-50.010"),
        ((0, 100.5, 100.5, 0), "dyf_stroke", "fixed Y mover stroke [-100, 100]"),
        ((0, 0, -100.5, 0), "dym_stroke", "mobile Y mover stroke"),
        ((0, -70, 70, 0), "rail_travel", "would slide"),
        ((0, -160, 160, 0), "support_reach", "support length 300"),
        ((0, 0, 0, 15.5), "theta_range", "sting tip range [-15, 15]"),
        ((math.nan, 0, 0, 0), "finite", "dx_mm=nan"),
        ((0, 0, math.inf, 0), "finite", "dym_mm=inf"),
    ],
)
def test_each_limit_is_named(movers, limit, text):
    refusal = check_movers(WS, *movers)[0]
    assert refusal is not None
    assert refusal.limit == limit
    assert text in refusal.reason


def test_rail_travel_boundary_is_exact():
    # The rail allows L (1 - cos beta) <= 25 mm: just inside and just outside.
    beta_max = math.acos(1 - 25 / 300)
    diff = 300 * math.sin(beta_max)
    assert limit_of(0.0, -diff / 2 + 1e-6, diff / 2 - 1e-6, 0.0) is None
    assert limit_of(0.0, -diff / 2 - 1e-3, diff / 2 + 1e-3, 0.0) == "rail_travel"
    assert WS.max_beta_deg == pytest.approx(math.degrees(beta_max))


def test_arrays_get_one_reason_per_element():
    refusals = check_movers(WS, np.array([0.0, 400.0, 10.0]), 0.0, np.array([0.0, 0.0, 101.0]), 0.0)
    assert [r and r.limit for r in refusals] == [None, "dx_stroke", "dym_stroke"]


def test_solve_pose_refuses_beta_out_of_reach_as_a_limit():
    with pytest.raises(LimitError) as info:
        solve_pose(RIG, 0.0, 0.0, 95.0, 0.0)
    assert info.value.limit == "support_reach"
    with pytest.raises(LimitError) as info:
        solve_pose(RIG, 0.0, 0.0, 30.0, 0.0)
    assert info.value.limit == "rail_travel"


def test_solve_movers_checks_before_forward():
    with pytest.raises(LimitError, match="fixed Y mover stroke"):
        solve_movers(RIG, 0.0, 150.0, 150.0, 0.0)


@given(st.floats(-1e4, 1e4), st.sampled_from([200.0, 640.0, 3.3]))
def test_steps_round_to_the_nearest_whole_step(mm, steps_per_mm):
    steps = mm_to_steps(mm, steps_per_mm)
    assert isinstance(steps, int)
    assert abs(steps_to_mm(steps, steps_per_mm) - mm) <= 0.5 / steps_per_mm + 1e-12


def test_rounding_error_stays_within_the_bound():
    rng = np.random.default_rng(7)
    scale = RIG.steps_per_mm
    for _ in range(200):
        x, y, alpha, theta = rng.uniform(50, 200), rng.uniform(-40, 40), rng.uniform(-5, 5), 0.0
        movers, steps = solve_pose(RIG, x, y, alpha, theta)
        assert steps == to_steps(movers, scale)
        achieved = achieved_pose(steps, scale, theta, RIG.geometry)
        bound = rounding_bound(movers, scale, theta, RIG.geometry)
        assert abs(achieved.x_mm - x) <= bound.x_mm * 1.001
        assert abs(achieved.y_mm - y) <= bound.y_mm * 1.001
        assert abs(achieved.alpha_deg - alpha) <= bound.alpha_deg * 1.001


def test_resolution_of_the_ttp_at_rest():
    # 200 steps/mm: half a step is 2.5 um per mover. The paper's 0.001 deg
    # "ideal" precision is one step over the 300 mm support.
    movers, _ = solve_pose(RIG, 0.0, 0.0, 0.0, 0.0)
    bound = rounding_bound(movers, RIG.steps_per_mm, 0.0, RIG.geometry)
    half_step = 0.5 / 200
    assert bound.alpha_deg == pytest.approx(math.degrees(2 * half_step / 300), rel=1e-9)
    # x: dx contributes half a step; the Y movers tilt the sting (lever S_Y).
    assert bound.x_mm == pytest.approx(half_step * (1 + 2 * 332 / 300), rel=1e-9)
    pose = forward(movers.dx_mm + half_step, movers.dyf_mm, movers.dym_mm, 0.0)
    assert pose.x_mm == pytest.approx(half_step)
