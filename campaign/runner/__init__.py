"""The runner: a campaign walked along its route, operator in control (docs/runner.md).

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.runner.measurement import PoseMovers as PoseMovers
    from campaign.runner.measurement import measured_of as measured_of
    from campaign.runner.operator import Answer as Answer
    from campaign.runner.operator import AutoOperator as AutoOperator
    from campaign.runner.operator import ConditionsChoice as ConditionsChoice
    from campaign.runner.operator import Decision as Decision
    from campaign.runner.operator import Operator as Operator
    from campaign.runner.operator import Recovery as Recovery
    from campaign.runner.operator import TerminalOperator as TerminalOperator
    from campaign.runner.progress import Motion as Motion
    from campaign.runner.progress import progress_line as progress_line
    from campaign.runner.session import Outcome as Outcome
    from campaign.runner.session import RunOptions as RunOptions
    from campaign.runner.session import Session as Session
    from campaign.runner.sim_firmware import in_process_can_firmware as in_process_can_firmware
    from campaign.runner.start import DEMO_MATRIX as DEMO_MATRIX
    from campaign.runner.start import TRAJECTORY_DEMO_DAQ as TRAJECTORY_DEMO_DAQ
    from campaign.runner.start import TRAJECTORY_DEMO_MATRIX as TRAJECTORY_DEMO_MATRIX
    from campaign.runner.start import RunRequest as RunRequest
    from campaign.runner.start import run_campaign as run_campaign
    from campaign.runner.unattended import YES_ON_REAL_HARDWARE as YES_ON_REAL_HARDWARE
    from campaign.runner.unattended import simulated_driver as simulated_driver
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)
