"""`--yes` on a real rig: refused unless asked for by name, and never a reset or homing.

`--yes` answers every question for nobody. On a simulator nobody is at risk; on a
rig behind a serial or CAN link a person must choose to run it unattended, with
`--yes-on-real-hardware`, and even then the AutoOperator never resets a fault or
an e-stop and never homes the movers (`AutoOperator.simulator` stays False).
"""

from __future__ import annotations

from campaign.errors import InvalidInput
from campaign.runner.operator import AutoOperator, Operator
from drivers.errors import InvalidDriverSpec
from drivers.uri import parse_driver_spec

YES_ON_REAL_HARDWARE = "--yes-on-real-hardware"


def simulated_driver(driver_spec: str, sim_firmware: bool = False) -> bool:
    """Whether the host itself simulates the rig: `sim...`, or `can:virtual:CHANNEL` with
    the CAN firmware simulator this process runs (`--sim-firmware`; python-can's virtual
    bus reaches no other process). Every other serial and CAN driver is a real rig as far
    as the host can know, even one that `cts firmware-sim` answers."""
    try:
        spec = parse_driver_spec(driver_spec)
    except InvalidDriverSpec:
        return False  # not a simulator; opening it says what is wrong
    if spec.kind == "sim":
        return True
    return sim_firmware and spec.kind == "can" and spec.interface == "virtual"


def refuse_unattended_hardware(
    driver_spec: str, sim_firmware: bool, yes: bool, on_real_hardware: bool, operator: Operator
) -> None:
    """Raise InvalidInput (exit 2, nothing read or moved) for `--yes` on a real rig without
    `--yes-on-real-hardware`, and for an operator that would reset or home a real rig."""
    if on_real_hardware and not yes:
        raise InvalidInput(f"{YES_ON_REAL_HARDWARE} goes with --yes; nothing moved")
    if simulated_driver(driver_spec, sim_firmware):
        return
    if (yes or not operator.interactive) and not on_real_hardware:
        raise InvalidInput(
            f"--yes refused on a real rig ({driver_spec}): nobody would decide at the "
            f"terminal; run without --yes, or add {YES_ON_REAL_HARDWARE} (it still never "
            "resets a fault or homes the movers); nothing moved"
        )
    if isinstance(operator, AutoOperator) and operator.simulator:
        raise InvalidInput(
            f"an operator for a simulator would reset and home a real rig ({driver_spec}); "
            "nothing moved"
        )
