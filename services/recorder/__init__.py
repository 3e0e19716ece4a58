"""The recorder service and the record / replay / info / recover tools for MCAP sessions.

``python -m scoutworker.services.recorder -o run.mcap`` records a mission over Zenoh (rosbag2's
``ros2 bag record``); ``info``, ``replay`` and ``recover`` subcommands work on the files.
"""

from scoutworker.services.recorder.info import format_info, info
from scoutworker.services.recorder.record import (
    READ_ERRORS,
    UNKNOWN_TYPE,
    CorruptRecordingError,
    Recorder,
    RecorderError,
    RecordingExistsError,
    RecordingNotFoundError,
    RecordingSummary,
    recording_files,
    split_path,
)
from scoutworker.services.recorder.recover import RecoverCounts, recover
from scoutworker.services.recorder.replay import iter_recorded, replay

__all__ = [
    "CorruptRecordingError", "READ_ERRORS", "Recorder", "RecorderError", "RecordingExistsError",
    "RecordingNotFoundError", "RecordingSummary", "RecoverCounts", "UNKNOWN_TYPE", "format_info",
    "info", "iter_recorded", "recording_files", "recover", "replay", "split_path",
]
