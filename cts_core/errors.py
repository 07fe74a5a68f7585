"""Errors raised by the pure core. Each carries a reason a person can act on."""

from __future__ import annotations


class CtsCoreError(ValueError):
    """Base of every refusal raised by `cts_core`."""


class KinematicsError(CtsCoreError):
    """Input the kinematics cannot map: NaN, infinities, or out of the support's reach.

    `index` is the position of the first offending element for array input,
    None for scalars.
    """

    def __init__(self, reason: str, index: int | None = None) -> None:
        self.reason = reason
        self.index = index
        where = f" (element {index})" if index is not None else ""
        super().__init__(f"{reason}{where}")


class LimitError(CtsCoreError):
    """A target outside the rig's workspace: a stroke, the rail travel, theta's range."""

    def __init__(self, limit: str, reason: str) -> None:
        self.limit = limit
        self.reason = reason
        super().__init__(reason)
