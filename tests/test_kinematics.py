"""Forward and inverse kinematics: exactness, vectorisation, refusals."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cts_core import TTP_GEOMETRY, KinematicsError, forward, inverse, jacobian, nodes
from schemas.rig import load_rig

RIG = load_rig("ttp")
WS = RIG.workspace


def paper_eq_31_32(dx, dyf, dym, theta_deg):
    """Eqs. 31-33 exactly as printed (X mover's plane)."""
    L, sx, sy, st_ = 300.0, 299.141, 332.0, 182.109
    d = dym - dyf
    b = math.asin(d / L)
    th = math.radians(theta_deg)
    x = (
        dx
        - 153.25
        + math.sqrt(L**2 - d**2) / 2
        - sx * math.cos(b)
        + sy * d / L
        - st_ * math.cos(b - th)
    )
    y = dyf - 128 + d / 2 - sy * math.cos(b) - sx * d / L - st_ * math.sin(b - th)
    return x, y, math.degrees(th - b)


def paper_inverse_as_printed(x, y, alpha_deg, theta_deg):
    """The paper's closed-form inverse (section 3, last three equations) as printed."""
    sx, sy, st_ = 299.141, 332.0, 182.109
    b = math.radians(theta_deg - alpha_deg)
    a = math.radians(alpha_deg)
    dyf = y + (sx - 150) * math.sin(b) + sy * math.cos(b) + st_ * math.sin(-a) - 332
    dym = y + (sx + 150) * math.sin(b) + sy * math.cos(b) + st_ * math.sin(-a) - 332
    dx = x + sx * math.cos(b) - sy * math.sin(b) + st_ * math.cos(-a) - 331.25
    return dx, dyf, dym


# Movers inside the rig's workspace: |dym - dyf| is kept within the rail travel.
max_diff = WS.support_length_mm * math.sin(math.radians(WS.max_beta_deg))
movers = st.tuples(
    st.floats(WS.dx_mm.min, WS.dx_mm.max),
    st.floats(WS.dyf_mm.min, WS.dyf_mm.max),
    st.floats(-max_diff, max_diff),
    st.floats(WS.theta_deg.min, WS.theta_deg.max),
)


@given(movers)
def test_forward_matches_the_papers_eqs_31_to_33(q):
    dx, dyf, diff, theta = q
    pose = forward(dx, dyf, dyf + diff, theta)
    x, y, alpha = paper_eq_31_32(dx, dyf, dyf + diff, theta)
    x0, y0 = TTP_GEOMETRY.pm_rest_absolute_mm
    assert pose.x_mm == pytest.approx(x - x0, abs=1e-9)
    assert pose.y_mm == pytest.approx(y - y0, abs=1e-9)
    assert pose.alpha_deg == pytest.approx(alpha, abs=1e-12)


@given(movers)
def test_closed_form_matches_the_node_chain(q):
    dx, dyf, diff, theta = q
    pose = forward(dx, dyf, dyf + diff, theta)
    n = nodes(dx, dyf, dyf + diff, theta)
    assert float(n.pm_x_mm) == pytest.approx(pose.x_mm, abs=1e-9)
    assert float(n.pm_y_mm) == pytest.approx(pose.y_mm, abs=1e-9)
    # The mobile pin stays one support length from the fixed pin.
    span = math.hypot(
        float(n.mobile_pin_x_mm - n.fixed_pin_x_mm), float(n.mobile_pin_y_mm - n.fixed_pin_y_mm)
    )
    assert span == pytest.approx(300.0, abs=1e-9)


@given(movers)
def test_inverse_of_forward_is_identity(q):
    dx, dyf, diff, theta = q
    dym = dyf + diff
    pose = forward(dx, dyf, dym, theta)
    back = inverse(pose.x_mm, pose.y_mm, pose.alpha_deg, theta)
    assert back.dx_mm == pytest.approx(dx, abs=1e-9)
    assert back.dyf_mm == pytest.approx(dyf, abs=1e-9)
    assert back.dym_mm == pytest.approx(dym, abs=1e-9)
    assert back.beta_deg == pytest.approx(pose.beta_deg, abs=1e-9)


poses = st.tuples(
    st.floats(-100, 400),
    st.floats(-200, 200),
    st.floats(-40, 40),
    st.floats(WS.theta_deg.min, WS.theta_deg.max),
)


@given(poses)
def test_forward_of_inverse_is_identity(p):
    x, y, alpha, theta = p
    m = inverse(x, y, alpha, theta)
    pose = forward(m.dx_mm, m.dyf_mm, m.dym_mm, theta)
    assert pose.x_mm == pytest.approx(x, abs=1e-9)
    assert pose.y_mm == pytest.approx(y, abs=1e-9)
    assert pose.alpha_deg == pytest.approx(alpha, abs=1e-9)


def test_papers_printed_dx_equation_is_off_by_half_support_cos_beta():
    # The paper's D_XT has S_X where (S_X - 150) belongs: at the origin it asks
    # for a 150 mm X move that would put the model 150 mm downstream.
    dx, dyf, dym = paper_inverse_as_printed(0.0, 0.0, 0.0, 0.0)
    assert dx == pytest.approx(150.0)
    assert (dyf, dym) == pytest.approx((0.0, 0.0), abs=1e-12)
    for x, y, alpha, theta in [(20, -10, 2, 0), (50, 30, -5, 4), (0, 0, 10, 12)]:
        p_dx, p_dyf, p_dym = paper_inverse_as_printed(x, y, alpha, theta)
        m = inverse(float(x), float(y), float(alpha), float(theta))
        beta = math.radians(theta - alpha)
        assert p_dyf == pytest.approx(m.dyf_mm, abs=1e-9)
        assert p_dym == pytest.approx(m.dym_mm, abs=1e-9)
        assert p_dx - m.dx_mm == pytest.approx(150 * math.cos(beta), abs=1e-9)


def test_vectorised_equals_scalar():
    rng = np.random.default_rng(1)
    n = 500
    x, y = rng.uniform(-50, 300, n), rng.uniform(-150, 150, n)
    alpha, theta = rng.uniform(-20, 20, n), rng.uniform(-15, 15, n)
    m = inverse(x, y, alpha, theta)
    p = forward(m.dx_mm, m.dyf_mm, m.dym_mm, theta)
    for i in range(0, n, 37):
        ms = inverse(float(x[i]), float(y[i]), float(alpha[i]), float(theta[i]))
        assert m.dx_mm[i] == pytest.approx(ms.dx_mm, abs=1e-12)
        assert m.dym_mm[i] == pytest.approx(ms.dym_mm, abs=1e-12)
        ps = forward(ms.dx_mm, ms.dyf_mm, ms.dym_mm, float(theta[i]))
        assert p.y_mm[i] == pytest.approx(ps.y_mm, abs=1e-12)
    assert isinstance(forward(1.0, 2.0, 3.0, 0.0).x_mm, float)
    assert forward(np.zeros((2, 3)), 0.0, 1.0, 0.0).x_mm.shape == (2, 3)


def test_scalar_broadcasts_against_array():
    p = forward(np.array([0.0, 10.0]), 0.0, 0.0, 0.0)
    assert p.x_mm == pytest.approx([0.0, 10.0])
    assert p.y_mm == pytest.approx([0.0, 0.0])


def test_jacobian_matches_finite_differences():
    q = np.array([40.0, -20.0, 15.0])
    theta = 5.0
    jac = jacobian(*q, theta)
    eps = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = eps
        hi, lo = forward(*(q + dq), theta), forward(*(q - dq), theta)
        col = [
            (hi.x_mm - lo.x_mm) / (2 * eps),
            (hi.y_mm - lo.y_mm) / (2 * eps),
            (hi.alpha_deg - lo.alpha_deg) / (2 * eps),
        ]
        assert jac[:, j] == pytest.approx(col, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("position", range(4))
def test_forward_refuses_non_finite_input(bad, position):
    args = [1.0, 2.0, 3.0, 0.0]
    args[position] = bad
    name = ["dx_mm", "dyf_mm", "dym_mm", "theta_deg"][position]
    with pytest.raises(KinematicsError, match=f"{name}=.*not a finite number"):
        forward(*args)
    arr = [np.full(3, v) for v in args]
    arr[position][:] = [0.0, bad, 0.0]
    with pytest.raises(KinematicsError) as info:
        forward(*arr)
    assert info.value.index == 1


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_inverse_refuses_non_finite_input(bad):
    with pytest.raises(KinematicsError, match="alpha_deg"):
        inverse(0.0, 0.0, bad, 0.0)
    with pytest.raises(KinematicsError, match="y_mm") as info:
        inverse(np.zeros(4), np.array([0, 0, 0, bad]), 0.0, 0.0)
    assert info.value.index == 3


def test_forward_refuses_support_out_of_reach():
    with pytest.raises(KinematicsError, match="support's reach"):
        forward(0.0, -150.0, 150.0, 0.0)
    with pytest.raises(KinematicsError, match="support's reach") as info:
        forward(0.0, np.array([0.0, 0.0, -200.0]), np.array([0.0, 10.0, 200.0]), 0.0)
    assert info.value.index == 2


def test_inverse_refuses_beta_beyond_ninety_degrees():
    with pytest.raises(KinematicsError, match="beta must lie strictly between"):
        inverse(0.0, 0.0, -80.0, 10.0)
    # Results are never NaN: the refusal comes instead.
    with pytest.raises(KinematicsError):
        inverse(np.zeros(2), np.zeros(2), np.array([0.0, 120.0]), 0.0)
