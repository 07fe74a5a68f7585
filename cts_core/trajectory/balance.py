"""The balance's loads, as the DAQ names them, reduced to the store's coefficients.

A run matrix names which values of the `acquire` step's reply are the normal
force, the axial force and the pitching moment, in which unit and which sign.
`read_loads` turns them into cts's convention (body axes at the balance centre
P_M; normal force up, axial force aft, pitching moment nose-up; N and N m), and
`coefficients` divides them by the tunnel's dynamic pressure and the model's
reference area and length (the full-scale ones times the scale, squared for
the area): the coefficients are the model's, and the store's at full scale.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from ..errors import CtsCoreError
from .model import Coefficients, Store

FORCE_UNITS_N = {"N": 1.0, "kN": 1000.0, "lbf": 4.4482216152605}
MOMENT_UNITS_NM = {
    "N*m": 1.0,
    "N*mm": 1e-3,
    "kN*m": 1000.0,
    "lbf*in": 0.1129848290276167,
    "lbf*ft": 1.3558179483314004,
}


@dataclass(frozen=True)
class Channel:
    """One value of the reply: its name, its unit in SI (N or N m per unit) and its sign
    (+1 where the DAQ's positive direction is cts's)."""

    value: str
    si_per_unit: float
    sign: float


@dataclass(frozen=True)
class Balance:
    normal: Channel
    axial: Channel
    moment: Channel


@dataclass(frozen=True)
class Loads:
    """The model's loads in cts's convention (N, N m) at the balance centre."""

    normal_force_n: float
    axial_force_n: float
    pitching_moment_nm: float

    def as_json(self) -> dict[str, float]:
        return {
            "normal_force_N": self.normal_force_n,
            "axial_force_N": self.axial_force_n,
            "pitching_moment_Nm": self.pitching_moment_nm,
        }


def read_loads(balance: Balance, values: Mapping[str, float]) -> Loads:
    """The loads from the reply's values; raises CtsCoreError naming a missing value."""
    read = []
    for channel in (balance.normal, balance.axial, balance.moment):
        if channel.value not in values:
            raise CtsCoreError(f"the acquire reply has no value '{channel.value}'")
        value = float(values[channel.value])
        if not math.isfinite(value):
            raise CtsCoreError(f"the acquire reply's '{channel.value}' is not finite")
        read.append(channel.sign * channel.si_per_unit * value)
    return Loads(*read)


def coefficients(loads: Loads, q_pa: float, store: Store, scale: float) -> Coefficients:
    """The model's coefficients under the tunnel's dynamic pressure `q_pa`."""
    if not (math.isfinite(q_pa) and q_pa > 0):
        raise CtsCoreError(f"the tunnel's dynamic pressure must be > 0, got {q_pa!r} Pa")
    qs = q_pa * store.reference_area_m2 * scale * scale
    return Coefficients(
        cn=loads.normal_force_n / qs,
        ca=loads.axial_force_n / qs,
        cm=loads.pitching_moment_nm / (qs * store.reference_length_m * scale),
    )
