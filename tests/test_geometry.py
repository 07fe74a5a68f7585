"""The paper's published numbers, computed from its constants."""

import math

import pytest

from cts_core import TTP_GEOMETRY, CtsGeometry, forward, nodes


def test_pm_rest_position_matches_paper():
    # Paper, after eqs. 31-32: (-484.5 mm, -460 mm) with no displacement.
    x, y = TTP_GEOMETRY.pm_rest_absolute_mm
    assert x == pytest.approx(-484.5, abs=1e-9)
    assert y == pytest.approx(-460.0, abs=1e-9)


def test_p2_polar_form_matches_paper():
    # Eq. 22: P2 = (446.89; 228 deg); the paper rounds the angle to whole degrees.
    radius, angle = TTP_GEOMETRY.p2_polar
    assert radius == pytest.approx(446.89, abs=0.005)
    assert round(angle) == 228
    assert angle == pytest.approx(227.98, abs=0.01)


def test_model_frame_offsets_are_the_papers_constants():
    # Eqs. 34 and 35 print 331.25 and 332.
    assert TTP_GEOMETRY.model_origin_offset_x_mm == pytest.approx(331.25, abs=1e-9)
    assert TTP_GEOMETRY.model_origin_offset_y_mm == pytest.approx(332.0, abs=1e-9)


def test_model_frame_origin_is_zero_pose():
    pose = forward(0.0, 0.0, 0.0, 0.0)
    assert (pose.x_mm, pose.y_mm, pose.alpha_deg, pose.beta_deg) == pytest.approx(
        (0, 0, 0, 0), abs=1e-12
    )


def test_derived_values_follow_a_new_sting():
    g = CtsGeometry(sting_sx_mm=250.0, sting_sy_mm=300.0, sting_tip_mm=100.0)
    assert g.model_origin_offset_x_mm == pytest.approx(250 + 100 - 150)
    assert g.pm_rest_absolute_mm == pytest.approx((-3.25 - 250 - 100, -128 - 300))
    assert g.p2_polar[0] == pytest.approx(math.hypot(250, 300))
    # The origin of the model frame is still P_M at rest for the new sting.
    pose = forward(0.0, 0.0, 0.0, 0.0, g)
    assert (pose.x_mm, pose.y_mm) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_rest_nodes_sit_where_the_paper_puts_them():
    n = nodes(0.0, 0.0, 0.0, 0.0)
    x0, y0 = TTP_GEOMETRY.pm_rest_absolute_mm
    # P1 at rest is P0.2 = X torpedo - (3.25, 128) in the X mover's plane (eqs. 7-8).
    assert float(n.p1_x_mm) + x0 == pytest.approx(-3.25)
    assert float(n.p1_y_mm) + y0 == pytest.approx(-128.0)
    # P2 is (-S_X, -S_Y) from P1 (eqs. 20-21).
    assert float(n.p2_x_mm - n.p1_x_mm) == pytest.approx(-299.141)
    assert float(n.p2_y_mm - n.p1_y_mm) == pytest.approx(-332.0)
    # The pins are half a support either side of P1 (eq. 9).
    assert float(n.mobile_pin_x_mm - n.fixed_pin_x_mm) == pytest.approx(300.0)
    assert float(n.mobile_rail_mm) == 0.0


@pytest.mark.parametrize("field", ["support_length_mm", "sting_tip_mm"])
def test_geometry_refuses_non_positive_lengths(field):
    with pytest.raises(ValueError, match=field):
        CtsGeometry(**{field: 0.0})


def test_geometry_refuses_nan():
    with pytest.raises(ValueError, match="sting_sx_mm"):
        CtsGeometry(sting_sx_mm=float("nan"))
