"""The runner: a campaign walked along its route, operator in control (docs/runner.md).

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "DEMO_MATRIX": "start",
    "TRAJECTORY_DEMO_DAQ": "start",
    "TRAJECTORY_DEMO_MATRIX": "start",
    "RunRequest": "start",
    "run_campaign": "start",
    "Outcome": "session",
    "RunOptions": "session",
    "Session": "session",
    "Answer": "operator",
    "AutoOperator": "operator",
    "ConditionsChoice": "operator",
    "Decision": "operator",
    "Operator": "operator",
    "Recovery": "operator",
    "TerminalOperator": "operator",
    "in_process_can_firmware": "sim_firmware",
    "YES_ON_REAL_HARDWARE": "unattended",
    "simulated_driver": "unattended",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.runner.operator import (
        Answer,
        AutoOperator,
        ConditionsChoice,
        Decision,
        Operator,
        Recovery,
        TerminalOperator,
    )
    from campaign.runner.session import Outcome, RunOptions, Session
    from campaign.runner.sim_firmware import in_process_can_firmware
    from campaign.runner.start import (
        DEMO_MATRIX,
        TRAJECTORY_DEMO_DAQ,
        TRAJECTORY_DEMO_MATRIX,
        RunRequest,
        run_campaign,
    )
    from campaign.runner.unattended import YES_ON_REAL_HARDWARE, simulated_driver
