"""The air: the ICAO standard atmosphere to 32 km and the dynamic pressure of a flow.

The layers below 32 km (ISO 2533): a lapse of -6.5 K/km to 11 km, isothermal
216.65 K to 20 km, +1 K/km to 32 km. Pressure follows the hydrostatic
equation in each layer, with geopotential altitude (the difference from
geometric altitude is below 0.5 % up to 32 km and is ignored).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import CtsCoreError

GAMMA_AIR = 1.4  # ratio of specific heats
R_AIR_J_KG_K = 287.05287  # specific gas constant of dry air
G0_M_S2 = 9.80665  # standard gravity
SEA_LEVEL_PRESSURE_PA = 101_325.0
SEA_LEVEL_TEMPERATURE_K = 288.15
MAX_ALTITUDE_M = 32_000.0

# (base altitude m, base temperature K, lapse K/m); base pressures follow from them.
_LAYERS = ((0.0, 288.15, -0.0065), (11_000.0, 216.65, 0.0), (20_000.0, 216.65, 0.001))


@dataclass(frozen=True)
class Air:
    """The air at an altitude."""

    pressure_pa: float
    temperature_k: float
    density_kg_m3: float
    speed_of_sound_m_s: float


def _layer_pressure(p0: float, t0: float, lapse: float, dh: float) -> float:
    if lapse == 0.0:
        return p0 * math.exp(-G0_M_S2 * dh / (R_AIR_J_KG_K * t0))
    return p0 * math.pow(1.0 + lapse * dh / t0, -G0_M_S2 / (R_AIR_J_KG_K * lapse))


def standard_atmosphere(altitude_m: float) -> Air:
    """The ISA at `altitude_m` (0 to 32 km); raises CtsCoreError outside."""
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= MAX_ALTITUDE_M):
        raise CtsCoreError(
            f"altitude {altitude_m:g} m is outside the standard atmosphere's 0 to "
            f"{MAX_ALTITUDE_M:g} m"
        )
    pressure, temperature = SEA_LEVEL_PRESSURE_PA, SEA_LEVEL_TEMPERATURE_K
    for base, t_base, lapse in _LAYERS:
        if altitude_m < base:
            break
        tops = [b for b, _, _ in _LAYERS if b > base]
        dh = min(altitude_m, tops[0] if tops else MAX_ALTITUDE_M) - base
        pressure = _layer_pressure(pressure, t_base, lapse, dh)
        temperature = t_base + lapse * dh
    density = pressure / (R_AIR_J_KG_K * temperature)
    return Air(pressure, temperature, density, math.sqrt(GAMMA_AIR * R_AIR_J_KG_K * temperature))


def dynamic_pressure_pa(mach: float, static_pressure_pa: float) -> float:
    """q = (gamma / 2) p M^2, from the static pressure and the Mach number."""
    return 0.5 * GAMMA_AIR * static_pressure_pa * mach * mach


def static_from_total_pa(total_pressure_pa: float, mach: float) -> float:
    """The static pressure of an isentropic flow at `mach` from its total pressure."""
    g = GAMMA_AIR
    return total_pressure_pa * math.pow(1.0 + 0.5 * (g - 1.0) * mach * mach, -g / (g - 1.0))


def tunnel_dynamic_pressure_pa(mach: float, pressure_pa: float, pressure_is: str) -> float:
    """The tunnel's dynamic pressure from its Mach number and its pressure, which is the
    static pressure (`pressure_is` "static") or the total pressure ("total")."""
    if pressure_is == "total":
        pressure_pa = static_from_total_pa(pressure_pa, mach)
    elif pressure_is != "static":
        raise CtsCoreError(f"the tunnel's pressure is 'static' or 'total', not '{pressure_is}'")
    return dynamic_pressure_pa(mach, pressure_pa)
