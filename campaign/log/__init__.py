"""The campaign log: its channels, the crash-safe writer, the reader, resuming (docs/log-format.md).

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "ACQUISITION": "channels",
    "TRAJECTORY": "channels",
    "ALL_CHANNELS": "channels",
    "COMMAND": "channels",
    "CONDITIONS": "channels",
    "EVENT": "channels",
    "OUTCOME_METADATA": "channels",
    "POINT": "channels",
    "POSE_TRANSFORM": "channels",
    "POSE_COMMANDED": "channels",
    "FRAME": "channels",
    "SCENE": "channels",
    "MARKERS": "channels",
    "SAMPLE": "channels",
    "Channel": "channels",
    "NAMED_NUMBERS": "channels",
    "STEP_RUN_FIELDS": "channels",
    "object_schema": "channels",
    "encode_pose": "channels",
    "encode_sample": "channels",
    "trajectory_marker": "foxglove_scene",
    "LogFailed": "writer",
    "LogWriter": "writer",
    "PartialLogExists": "writer",
    "finite_or_none": "writer",
    "sha256": "writer",
    "LogFormatError": "reader",
    "RawLog": "reader",
    "read_log": "reader",
    "CampaignLocked": "lock",
    "locked_chain": "lock",
    "Prior": "resume",
    "Flown": "resume",
    "ResumeError": "resume",
    "describe_changes": "resume",
    "read_prior": "resume",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.log.channels import (
        ACQUISITION,
        ALL_CHANNELS,
        COMMAND,
        CONDITIONS,
        EVENT,
        FRAME,
        MARKERS,
        NAMED_NUMBERS,
        OUTCOME_METADATA,
        POINT,
        POSE_COMMANDED,
        POSE_TRANSFORM,
        SAMPLE,
        SCENE,
        STEP_RUN_FIELDS,
        TRAJECTORY,
        Channel,
        encode_pose,
        encode_sample,
        object_schema,
    )
    from campaign.log.foxglove_scene import trajectory_marker
    from campaign.log.lock import CampaignLocked, locked_chain
    from campaign.log.reader import LogFormatError, RawLog, read_log
    from campaign.log.resume import Flown, Prior, ResumeError, describe_changes, read_prior
    from campaign.log.writer import (
        LogFailed,
        LogWriter,
        PartialLogExists,
        finite_or_none,
        sha256,
    )
