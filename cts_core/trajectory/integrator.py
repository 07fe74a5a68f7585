"""Explicit integration one derivative at a time, so that each derivative can be measured.

In a captive trajectory every derivative needs the loads at a pose, and the
loads are measured: the rig moves the model there, the balance reads them.
So the integrator never calls a function; it says where it needs the next
derivative (`request`) and is given it (`supply`). A Runge-Kutta method asks
at each of its stages (the rig visits each stage's pose); Adams-Bashforth 2
asks once a step, reusing the previous step's derivative, after a first step
of Heun's method (whose local error, O(h^3), keeps the method's global order 2).

| method | order | derivatives a step |
|---|---|---|
| euler | 1 | 1 |
| heun | 2 | 2 |
| rk4 | 4 | 4 |
| ab2 | 2 | 1 (2 for the first step) |

The time of step n is n * dt (never a running sum), so a long trajectory ends
on its last step exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import CtsCoreError

if TYPE_CHECKING:
    from ..kinematics import FloatArray


@dataclass(frozen=True)
class Method:
    """An explicit method: its Butcher tableau (a, b, c), or, `multistep`, Adams-Bashforth 2
    after a first step of the tableau's method."""

    name: str
    order: int
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    multistep: bool = False

    @property
    def stages(self) -> int:
        return len(self.b)

    def evaluations(self, steps: int) -> int:
        """How many derivatives (rig poses) `steps` steps need."""
        if steps <= 0:
            return 0
        return self.stages + (steps - 1) if self.multistep else self.stages * steps


_HEUN = ((), (1.0,)), (0.5, 0.5), (0.0, 1.0)
METHODS: dict[str, Method] = {
    "euler": Method("euler", 1, ((),), (1.0,), (0.0,)),
    "heun": Method("heun", 2, *_HEUN),
    "rk4": Method(
        "rk4",
        4,
        ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
        (1 / 6, 1 / 3, 1 / 3, 1 / 6),
        (0.0, 0.5, 0.5, 1.0),
    ),
    "ab2": Method("ab2", 2, *_HEUN, multistep=True),
}


def method_named(name: str) -> Method:
    try:
        return METHODS[name]
    except KeyError:
        raise CtsCoreError(
            f"unknown integration method '{name}' (known: {', '.join(METHODS)})"
        ) from None


class Integrator:
    """y' = f(t, y) from (t0 = 0, y0) in steps of dt, one supplied derivative at a time."""

    def __init__(self, method: Method, y0: FloatArray, dt_s: float) -> None:
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise CtsCoreError(f"the time step must be a finite number > 0, got {dt_s!r}")
        self.method = method
        self.dt_s = float(dt_s)
        self.step = 0  # completed steps
        self.y = np.array(y0, dtype=np.float64)
        self._k: list[FloatArray] = []  # this step's stage derivatives
        self._previous: FloatArray | None = None  # ab2: the derivative at the last step

    @property
    def t_s(self) -> float:
        """The time of the last completed step."""
        return self.step * self.dt_s

    @property
    def stage(self) -> int:
        """Which derivative of the current step comes next (0 is at the step's own state)."""
        return len(self._k)

    def request(self) -> tuple[float, FloatArray]:
        """(t, y) where the next derivative is needed."""
        s = len(self._k)
        if s == 0:
            return self.t_s, self.y
        h = self.dt_s
        y = self.y.copy()
        for a, k in zip(self.method.a[s], self._k, strict=False):
            if a:
                y += (h * a) * k
        return self.t_s + self.method.c[s] * h, y

    def supply(self, f: FloatArray) -> bool:
        """The derivative at the requested point; True when it completes a step."""
        f = np.asarray(f, dtype=np.float64)
        h = self.dt_s
        if self.method.multistep and self._previous is not None:
            self.y = self.y + h * (1.5 * f - 0.5 * self._previous)
            self._previous = f
            self.step += 1
            return True
        self._k.append(f)
        if len(self._k) < self.method.stages:
            return False
        if self.method.multistep:
            self._previous = self._k[0]
        step = np.zeros_like(self.y)
        for b, k in zip(self.method.b, self._k, strict=True):
            step += b * k
        self.y = self.y + h * step
        self._k = []
        self.step += 1
        return True
