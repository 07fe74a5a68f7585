"""The fixed geometry of a 3-DOF CTS of the TTP kind (seed paper, section 3).

Only the measured constants are stored; everything the paper prints as a
derived number (331.25, 332, P2 = (446.89; 228 deg), P_M at (-484.5; -460))
is computed from them, so that a new sting or support changes it by itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CtsGeometry:
    """Lengths of the support and sting, in millimetres.

    Frames (all in the pitch plane, X downstream, Y up):
    - the X mover's plane, origin P0.1 at the X torpedo's zero (eqs. 5-6);
    - P0.2 = X torpedo minus (p02_offset_x_mm, p02_offset_y_mm): the sting
      attachment P1 with both Y torpedoes at mid-course (eqs. 7-8);
    - the model frame used at every public edge: origin at P_M with all
      torpedoes at zero and theta = 0 (eqs. 34, 35).
    """

    support_length_mm: float = 300.0
    p02_offset_x_mm: float = 3.25
    p02_offset_y_mm: float = 128.0
    sting_sx_mm: float = 299.141
    sting_sy_mm: float = 332.0
    sting_tip_mm: float = 182.109
    # The sting tip's mounting error: the angle really mounted is theta + this.
    # Not in the paper (0 there); measured by `cts calibrate geometry`.
    theta_offset_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("support_length_mm", "sting_tip_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite length, got {value!r}")
        for name in (
            "p02_offset_x_mm",
            "p02_offset_y_mm",
            "sting_sx_mm",
            "sting_sy_mm",
            "theta_offset_deg",
        ):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")

    @property
    def half_support_mm(self) -> float:
        """Distance from each support pin to the sting attachment P1 (eq. 9)."""
        return self.support_length_mm / 2.0

    @property
    def model_origin_offset_x_mm(self) -> float:
        """The constant the paper prints as 331.25 in eq. 34: S_X + S_T - L/2."""
        return self.sting_sx_mm + self.sting_tip_mm - self.half_support_mm

    @property
    def model_origin_offset_y_mm(self) -> float:
        """The constant the paper prints as 332 in eq. 35: it equals S_Y."""
        return self.sting_sy_mm

    @property
    def p2_polar(self) -> tuple[float, float]:
        """P2 relative to P1 at beta = 0 as (radius_mm, angle_deg in [0, 360)) (eq. 22)."""
        radius = math.hypot(self.sting_sx_mm, self.sting_sy_mm)
        angle = math.degrees(math.atan2(-self.sting_sy_mm, -self.sting_sx_mm)) % 360.0
        return radius, angle

    @property
    def pm_rest_absolute_mm(self) -> tuple[float, float]:
        """P_M in the X mover's plane with all torpedoes at zero and theta = 0.

        The paper gives (-484.5; -460) after eqs. 31 and 32.
        """
        return (
            -self.p02_offset_x_mm - self.sting_sx_mm - self.sting_tip_mm,
            -self.p02_offset_y_mm - self.sting_sy_mm,
        )


TTP_GEOMETRY = CtsGeometry()
