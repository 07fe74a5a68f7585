"""The tunnel's side at a point: its data acquisition and conditions steps (docs/acquisition.md).

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "FileRecord": "step",
    "Reply": "step",
    "StepOutcome": "step",
    "parse_reply": "step",
    "run_step": "step",
    "MAX_OUTPUT_BYTES": "step",
    "serve_tcp": "sim",
    "InstrumentFrame": "instrument_sim",
    "NoTruth": "instrument_sim",
    "instrument_reply": "instrument_sim",
    "simulated_reply": "sim",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.daq.instrument_sim import InstrumentFrame, NoTruth, instrument_reply
    from campaign.daq.sim import serve_tcp, simulated_reply
    from campaign.daq.step import (
        MAX_OUTPUT_BYTES,
        FileRecord,
        Reply,
        StepOutcome,
        parse_reply,
        run_step,
    )
