"""Workspace limits of the movers, each refusal with a reason a person can act on."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, overload

from .errors import LimitError
from .kinematics import AXIS_NAMES

if TYPE_CHECKING:
    import numpy as np

    from .kinematics import BoolArray, FloatArray, Number
else:
    from .lazy_numpy import np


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


@dataclass(frozen=True)
class _Check:
    """One limit, over one target (`violated` a bool) or many (a bool array)."""

    limit: str
    violated: bool | BoolArray
    shown: tuple[Number, ...]  # what the reason names, shaped like `violated`
    reason: Callable[..., str]  # the reason, given `shown` at one target


@dataclass(frozen=True)
class _Ops:
    """The few functions the checks call, from `math` for one target or numpy for many."""

    not_finite: Callable[[Any], Any]
    abs: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]
    clip: Callable[[Any], Any]  # to [-1, 1]


_ONE = _Ops(
    not_finite=lambda v: not math.isfinite(v),
    abs=abs,
    sqrt=math.sqrt,
    clip=lambda v: max(-1.0, min(1.0, v)),
)
_MANY = _Ops(
    not_finite=lambda v: ~np.isfinite(v),
    abs=lambda v: np.abs(v),
    sqrt=lambda v: np.sqrt(v),
    clip=lambda v: np.clip(v, -1.0, 1.0),
)


def _checks(
    ws: Workspace, dx: Number, dyf: Number, dym: Number, theta: Number, ops: _Ops
) -> Iterator[_Check]:
    """Every limit, in the order of precedence: the first one failed is the one named.

    The same checks for one target and for many: only `ops` differs. Lazy, so that one
    target stops at its first failure (nothing is computed from a NaN).
    """
    for name, v in (("dx_mm", dx), ("dyf_mm", dyf), ("dym_mm", dym), ("theta_deg", theta)):
        yield _Check(
            "finite", ops.not_finite(v), (v,), f"{name}={{}} is not a finite number".format
        )
    theta_range = ws.theta_deg
    yield _Check(
        "theta_range",
        (theta < theta_range.min) | (theta > theta_range.max),
        (theta,),
        lambda t: f"theta_deg={t:g} outside the sting tip range {theta_range} deg",
    )
    diff = dym - dyf
    length = ws.support_length_mm
    yield _Check(
        "support_reach",
        ops.abs(diff) >= length,
        (diff,),
        lambda d: (
            f"|dym_mm - dyf_mm| = {abs(d):.3f} mm is not below the support length {length:g} mm"
        ),
    )
    s = ops.clip(diff / length)
    slide = length * (1.0 - ops.sqrt(1.0 - s * s))
    yield _Check(
        "rail_travel",
        slide > ws.mobile_rail_travel_mm,
        (slide, diff),
        lambda sl, d: (
            f"the mobile Y torpedo would slide {sl:.3f} mm on its rail "
            f"(|dym - dyf| = {abs(d):.3f} mm), beyond its travel of "
            f"{ws.mobile_rail_travel_mm:g} mm (|beta| <= {ws.max_beta_deg:.3f} deg)"
        ),
    )
    for (axis, label), v in zip(_LABELS.items(), (dx, dyf, dym), strict=True):
        stroke: Range = getattr(ws, f"{axis}_mm")
        yield _Check(
            f"{axis}_stroke",
            (v < stroke.min) | (v > stroke.max),
            (v,),
            f"{axis}_mm={{:.3f}} outside the {label} stroke {stroke} mm".format,
        )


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
    with np.errstate(invalid="ignore"):
        for check in _checks(ws, dx, dyf, dym, theta, _MANY):
            for i in np.flatnonzero(check.violated):
                if result[i] is None:
                    shown = (np.broadcast_to(v, dx.shape)[i] for v in check.shown)
                    result[i] = LimitError(check.limit, check.reason(*shown))
    return result


def first_refusal(
    ws: Workspace, dx_mm: float, dyf_mm: float, dym_mm: float, theta_deg: float
) -> LimitError | None:
    """The first limit a single target violates (as `check_movers` names it), or None."""
    for check in _checks(ws, dx_mm, dyf_mm, dym_mm, theta_deg, _ONE):
        if check.violated:
            return LimitError(check.limit, check.reason(*check.shown))
    return None


def check_movers_one(
    ws: Workspace, dx_mm: float, dyf_mm: float, dym_mm: float, theta_deg: float
) -> None:
    """Raise the first LimitError for a single target; return None when it is inside."""
    refusal = first_refusal(ws, dx_mm, dyf_mm, dym_mm, theta_deg)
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
