"""The campaign log: its channels, the crash-safe writer, the reader, resuming (docs/log-format.md).

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.log.channels import ACQUISITION as ACQUISITION
    from campaign.log.channels import ALL_CHANNELS as ALL_CHANNELS
    from campaign.log.channels import CALIBRATION_CHANNELS as CALIBRATION_CHANNELS
    from campaign.log.channels import CALIBRATION_FIT as CALIBRATION_FIT
    from campaign.log.channels import CALIBRATION_POINT as CALIBRATION_POINT
    from campaign.log.channels import COMMAND as COMMAND
    from campaign.log.channels import CONDITIONS as CONDITIONS
    from campaign.log.channels import EVENT as EVENT
    from campaign.log.channels import FRAME as FRAME
    from campaign.log.channels import INSTRUMENT as INSTRUMENT
    from campaign.log.channels import MARKERS as MARKERS
    from campaign.log.channels import NAMED_NUMBERS as NAMED_NUMBERS
    from campaign.log.channels import OUTCOME_METADATA as OUTCOME_METADATA
    from campaign.log.channels import POINT as POINT
    from campaign.log.channels import POSE_COMMANDED as POSE_COMMANDED
    from campaign.log.channels import POSE_TRANSFORM as POSE_TRANSFORM
    from campaign.log.channels import SAMPLE as SAMPLE
    from campaign.log.channels import SCENE as SCENE
    from campaign.log.channels import SIM_TRUE_POSE as SIM_TRUE_POSE
    from campaign.log.channels import STEP_RUN_FIELDS as STEP_RUN_FIELDS
    from campaign.log.channels import TRAJECTORY as TRAJECTORY
    from campaign.log.channels import Channel as Channel
    from campaign.log.channels import encode_pose as encode_pose
    from campaign.log.channels import encode_sample as encode_sample
    from campaign.log.channels import object_schema as object_schema
    from campaign.log.command import log_command as log_command
    from campaign.log.foxglove_scene import COMMANDED_FRAME as COMMANDED_FRAME
    from campaign.log.foxglove_scene import encode_pose_frame as encode_pose_frame
    from campaign.log.foxglove_scene import scene_update as scene_update
    from campaign.log.foxglove_scene import trajectory_marker as trajectory_marker
    from campaign.log.foxglove_scene import upright_frame as upright_frame
    from campaign.log.live import LiveAddressError as LiveAddressError
    from campaign.log.live import LiveView as LiveView
    from campaign.log.live import is_loopback as is_loopback
    from campaign.log.live import parse_address as parse_address
    from campaign.log.lock import CampaignLocked as CampaignLocked
    from campaign.log.lock import locked_chain as locked_chain
    from campaign.log.reader import LogFormatError as LogFormatError
    from campaign.log.reader import LostPart as LostPart
    from campaign.log.reader import RawLog as RawLog
    from campaign.log.reader import open_log as open_log
    from campaign.log.reader import read_header as read_header
    from campaign.log.reader import read_log as read_log
    from campaign.log.resume import Flown as Flown
    from campaign.log.resume import Prior as Prior
    from campaign.log.resume import ResumeError as ResumeError
    from campaign.log.resume import describe_changes as describe_changes
    from campaign.log.resume import mark_resumed as mark_resumed
    from campaign.log.resume import newest_of as newest_of
    from campaign.log.resume import read_prior as read_prior
    from campaign.log.resume import resumed_by as resumed_by
    from campaign.log.writer import LogFailed as LogFailed
    from campaign.log.writer import LogWriter as LogWriter
    from campaign.log.writer import PartialLogExists as PartialLogExists
    from campaign.log.writer import Synced as Synced
    from campaign.log.writer import finite_or_none as finite_or_none
    from campaign.log.writer import sha256 as sha256
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)
