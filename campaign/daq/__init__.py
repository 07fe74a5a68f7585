"""The tunnel's side at a point: its data acquisition and conditions steps (docs/acquisition.md).

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.daq.instrument_sim import InstrumentFrame as InstrumentFrame
    from campaign.daq.instrument_sim import NoTruth as NoTruth
    from campaign.daq.instrument_sim import instrument_reply as instrument_reply
    from campaign.daq.instrument_sim import read_mark as read_mark
    from campaign.daq.sim import serve_tcp as serve_tcp
    from campaign.daq.sim import simulated_reply as simulated_reply
    from campaign.daq.step import MAX_OUTPUT_BYTES as MAX_OUTPUT_BYTES
    from campaign.daq.step import FileRecord as FileRecord
    from campaign.daq.step import Reply as Reply
    from campaign.daq.step import StepOutcome as StepOutcome
    from campaign.daq.step import parse_reply as parse_reply
    from campaign.daq.step import run_step as run_step
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)
