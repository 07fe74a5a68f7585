"""The captive trajectory's dynamics: pure maths, no I/O (docs/trajectory.md).

The store's full-scale pitch-plane equations of motion (`forces`), integrated
one measured derivative at a time (`integrator`, `stepper`), the standard
atmosphere (`atmosphere`), the balance's loads to coefficients (`balance`) and
the mapping of the state onto the rig's model frame (`state`).
"""

from .atmosphere import (
    Air,
    dynamic_pressure_pa,
    standard_atmosphere,
    static_from_total_pa,
    tunnel_dynamic_pressure_pa,
)
from .balance import Balance, Channel, Loads, coefficients, read_loads
from .forces import Force, Forces, derivative, forces
from .integrator import METHODS, Integrator, Method, method_named
from .model import (
    NO_EJECTOR,
    Coefficients,
    Damping,
    Ejector,
    Flight,
    Model,
    Store,
    flight_at_altitude,
)
from .state import ModelPose, State, incidence_rad, model_pose, release_state
from .stepper import Ends, Evaluation, Stepper, Taken, fly, steps_for

__all__ = [
    "METHODS",
    "NO_EJECTOR",
    "Air",
    "Balance",
    "Channel",
    "Coefficients",
    "Damping",
    "Ejector",
    "Ends",
    "Evaluation",
    "Flight",
    "Force",
    "Forces",
    "Integrator",
    "Loads",
    "Method",
    "Model",
    "ModelPose",
    "State",
    "Stepper",
    "Store",
    "Taken",
    "coefficients",
    "derivative",
    "dynamic_pressure_pa",
    "flight_at_altitude",
    "fly",
    "forces",
    "incidence_rad",
    "method_named",
    "model_pose",
    "read_loads",
    "release_state",
    "standard_atmosphere",
    "static_from_total_pa",
    "steps_for",
    "tunnel_dynamic_pressure_pa",
]
