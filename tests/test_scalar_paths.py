"""One pose goes through `math`, many through numpy: the same formulas, the same answers,
and `cts ik` / `cts fk` never import numpy (cts_core/lazy_numpy.py)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cts_core.kinematics import jacobian, jacobian_rows, nodes
from cts_core.limits import check_movers, first_refusal
from cts_core.steps import rounding_bound, to_steps
from schemas.rig import load_rig

RIG = load_rig("ttp")
# Around and beyond every limit, NaN and infinities included.
MM = st.one_of(
    st.floats(-400, 400, allow_nan=False), st.sampled_from([math.nan, math.inf, -math.inf])
)
THETA = st.one_of(st.floats(-20, 20, allow_nan=False), st.just(math.nan))
INSIDE = st.tuples(
    st.floats(-50, 300), st.floats(-60, 60), st.floats(-60, 60), st.floats(-15, 15)
).filter(lambda m: abs(m[2] - m[1]) < 60)


@given(MM, MM, MM, THETA)
def test_one_target_is_refused_exactly_as_the_array_check_refuses_it(dx, dyf, dym, theta):
    one = first_refusal(RIG.workspace, dx, dyf, dym, theta)
    many = check_movers(RIG.workspace, np.array([dx]), np.array([dyf]), dym, theta)[0]
    assert (one is None) == (many is None)
    if one is not None:
        assert (one.limit, one.reason) == (many.limit, many.reason)


@given(INSIDE)
def test_the_chain_and_the_jacobian_of_one_pose_are_the_arrays(movers):
    dx, dyf, dym, theta = movers
    one = nodes(dx, dyf, dym, theta, RIG.geometry)
    many = nodes(np.array([dx]), dyf, dym, np.array([theta]), RIG.geometry)
    for name, value in vars(one).items():
        assert isinstance(value, float), name
        assert value == pytest.approx(float(getattr(many, name)[0]), rel=1e-12, abs=1e-9), name
    rows = jacobian_rows(dx, dyf, dym, theta, RIG.geometry)
    assert np.array(rows) == pytest.approx(jacobian(dx, dyf, dym, theta, RIG.geometry), rel=1e-12)
    assert np.array(rows) == pytest.approx(
        jacobian(np.array([dx]), dyf, dym, theta, RIG.geometry)[0], rel=1e-12
    )


@given(INSIDE)
def test_the_rounding_bound_is_the_sum_of_the_jacobian_times_half_a_step(movers):
    dx, dyf, dym, theta = movers
    from cts_core.kinematics import inverse

    pose = nodes(dx, dyf, dym, theta, RIG.geometry)
    m = inverse(pose.pm_x_mm, pose.pm_y_mm, pose.alpha_deg, theta, RIG.geometry)
    bound = rounding_bound(m, RIG.steps_per_mm, theta, RIG.geometry)
    half = 0.5 / np.array([*RIG.steps_per_mm.__dict__.values()])
    expected = np.abs(jacobian(m.dx_mm, m.dyf_mm, m.dym_mm, theta, RIG.geometry)) @ half
    assert [bound.x_mm, bound.y_mm, bound.alpha_deg] == pytest.approx(expected, rel=1e-12)
    assert isinstance(to_steps(m, RIG.steps_per_mm).dx_steps, int)


@pytest.mark.parametrize(
    "args",
    [
        ["ik", "--x", "20", "--y", "-10", "--alpha", "2"],
        ["fk", "--dx", "10", "--dyf", "-5", "--dym", "-5", "--json"],
        ["ik", "--x", "400", "--y", "0", "--alpha", "0"],  # refused: exit 2
    ],
)
def test_the_small_commands_never_import_numpy(args):
    code = (
        "import sys\nfrom campaign.cli import main\n"
        f"try:\n    main({args!r})\nexcept SystemExit as e:\n    code = e.code\n"
        "print('numpy' in sys.modules, code, file=sys.stderr)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    imported, exit_code = done.stderr.split()[-2:]
    assert imported == "False", done.stderr
    assert exit_code in ("0", "None", "2")
