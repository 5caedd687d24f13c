"""Robot logs as MCAP: read (JSON or ROS 2 CDR), write, and convert to and from trajectories."""

from prism_core.logs.errors import LogFormatError
from prism_core.logs.model import ChannelInfo, LogSummary, PhaseMarker, RobotLog, RobotStates
from prism_core.logs.reader import read_mcap
from prism_core.logs.writer import write_mcap

__all__ = [
    "ChannelInfo",
    "LogFormatError",
    "LogSummary",
    "PhaseMarker",
    "RobotLog",
    "RobotStates",
    "read_mcap",
    "write_mcap",
]
