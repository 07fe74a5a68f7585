"""Workspace limits of the movers, each refusal with a reason a person can act on."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import overload

import numpy as np

from .errors import LimitError
from .kinematics import AXIS_NAMES, BoolArray, FloatArray, Number


@dataclass(frozen=True)
class Range:
    """A closed interval [min, max] in the unit its owner's name gives."""

    min: float
    max: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min) and math.isfinite(self.max) and self.min <= self.max):
            raise ValueError(f"invalid range [{self.min}, {self.max}]")

    @overload
    def contains(self, value: float) -> bool: ...
    @overload
    def contains(self, value: FloatArray) -> BoolArray: ...
    def contains(self, value: Number) -> bool | BoolArray:
        return (value >= self.min) & (value <= self.max)

    def __str__(self) -> str:
        return f"[{self.min:g}, {self.max:g}]"


@dataclass(frozen=True)
class Workspace:
    """Where the movers may go.

    `mobile_rail_travel_mm` is how far the mobile Y torpedo can slide on its
    rail towards the fixed one, L (1 - cos beta), before it hits the end.
    """

    dx_mm: Range
    dyf_mm: Range
    dym_mm: Range
    theta_deg: Range
    mobile_rail_travel_mm: float
    support_length_mm: float

    @property
    def max_beta_deg(self) -> float:
        """The largest |beta| the rail and support allow."""
        ratio = 1.0 - self.mobile_rail_travel_mm / self.support_length_mm
        return math.degrees(math.acos(max(-1.0, min(1.0, ratio))))


_LABELS = dict(zip(AXIS_NAMES, ("X mover", "fixed Y mover", "mobile Y mover"), strict=True))


def check_movers(
    ws: Workspace, dx_mm: Number, dyf_mm: Number, dym_mm: Number, theta_deg: Number
) -> list[LimitError | None]:
    """One entry per element (broadcast): None where every limit holds, else the first violated.

    The checks run vectorised; messages are built only for refused elements.
    Non-finite values are refused too, so that no NaN ever reaches a driver.
    """
    arrays = np.broadcast_arrays(
        *(
            np.atleast_1d(np.asarray(v, dtype=np.float64))
            for v in (dx_mm, dyf_mm, dym_mm, theta_deg)
        )
    )
    dx, dyf, dym, theta = (a.ravel() for a in arrays)
    result: list[LimitError | None] = [None] * dx.size

    def refuse(mask: BoolArray, limit: str, reason: Callable[[int], str]) -> None:
        for i in np.flatnonzero(mask):
            if result[i] is None:
                result[i] = LimitError(limit, reason(int(i)))

    # The order below is the order of precedence: the first failed check is named.
    for name, v in (("dx_mm", dx), ("dyf_mm", dyf), ("dym_mm", dym), ("theta_deg", theta)):

        def not_finite(i: int, name: str = name, v: FloatArray = v) -> str:
            return f"{name}={v[i]} is not a finite number"

        refuse(~np.isfinite(v), "finite", not_finite)
    with np.errstate(invalid="ignore"):
        refuse(
            ~ws.theta_deg.contains(theta),
            "theta_range",
            lambda i: f"theta_deg={theta[i]:g} outside the sting tip range {ws.theta_deg} deg",
        )
        diff = dym - dyf
        length = ws.support_length_mm
        refuse(
            np.abs(diff) >= length,
            "support_reach",
            lambda i: (
                f"|dym_mm - dyf_mm| = {abs(diff[i]):.3f} mm is not below the support "
                f"length {length:g} mm"
            ),
        )
        s = np.clip(diff / length, -1.0, 1.0)
        slide = length * (1.0 - np.sqrt(1.0 - s * s))
        refuse(
            slide > ws.mobile_rail_travel_mm,
            "rail_travel",
            lambda i: (
                f"the mobile Y torpedo would slide {slide[i]:.3f} mm on its rail "
                f"(|dym - dyf| = {abs(diff[i]):.3f} mm), beyond its travel of "
                f"{ws.mobile_rail_travel_mm:g} mm (|beta| <= {ws.max_beta_deg:.3f} deg)"
            ),
        )
        for (axis, label), v in zip(_LABELS.items(), (dx, dyf, dym), strict=True):
            stroke: Range = getattr(ws, f"{axis}_mm")

            def outside(
                i: int,
                v: FloatArray = v,
                axis: str = axis,
                label: str = label,
                stroke: Range = stroke,
            ) -> str:
                return f"{axis}_mm={v[i]:.3f} outside the {label} stroke {stroke} mm"

            refuse(~stroke.contains(v), f"{axis}_stroke", outside)
    return result


def check_movers_one(
    ws: Workspace, dx_mm: float, dyf_mm: float, dym_mm: float, theta_deg: float
) -> None:
    """Raise the first LimitError for a single target; return None when it is inside."""
    refusal = check_movers(ws, dx_mm, dyf_mm, dym_mm, theta_deg)[0]
    if refusal is not None:
        raise refusal


def headroom_mm(ws: Workspace, dx_mm: float, dyf_mm: float, dym_mm: float) -> tuple[float, str]:
    """How far these movers are from the nearest workspace limit (a stroke end, the mobile
    Y torpedo's rail end), in mm, and which limit: negative outside it."""
    rooms = []
    for (axis, label), v in zip(_LABELS.items(), (dx_mm, dyf_mm, dym_mm), strict=True):
        stroke: Range = getattr(ws, f"{axis}_mm")
        rooms.append((v - stroke.min, f"the {label}'s stroke end {stroke.min:g} mm"))
        rooms.append((stroke.max - v, f"the {label}'s stroke end {stroke.max:g} mm"))
    s = max(-1.0, min(1.0, (dym_mm - dyf_mm) / ws.support_length_mm))
    slide = ws.support_length_mm * (1.0 - math.sqrt(1.0 - s * s))
    rooms.append((ws.mobile_rail_travel_mm - slide, "the mobile Y torpedo's rail end"))
    return min(rooms)
