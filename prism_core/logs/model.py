"""In-memory robot logs: robot-level states on one uniform time grid, plus what was read.

Conventions (the same everywhere in ``prism_core.logs``):

* time in seconds since the first resampled instant;
* joints in the order of ``RobotLog.joint_names`` (the scenario's order once matched);
* base position in the world (odometry) frame, orientation a unit quaternion ``(w, x, y, z)``
  (MuJoCo's order) rotating base-frame vectors into the world frame;
* base twist (linear and angular velocity) expressed in the **base (body) frame**, as
  ``nav_msgs/msg/Odometry`` does in its ``child_frame_id``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass
class RobotStates:
    """Robot-level state arrays, T samples: what a scenario converts to and from physics rows."""

    time: np.ndarray  # (T,)
    joint_pos: np.ndarray  # (T, J)
    joint_vel: np.ndarray  # (T, J)
    base_pos: np.ndarray  # (T, 3) world frame
    base_quat: np.ndarray  # (T, 4) w, x, y, z
    base_linvel: np.ndarray  # (T, 3) body frame
    base_angvel: np.ndarray  # (T, 3) body frame

    def __post_init__(self) -> None:
        for name in ("time", "joint_pos", "joint_vel", "base_pos", "base_quat", "base_linvel", "base_angvel"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @classmethod
    def fixed_base(cls, time: np.ndarray, joint_pos: np.ndarray, joint_vel: np.ndarray) -> RobotStates:
        """States of a robot whose base does not move (identity pose, zero twist)."""
        n = len(time)
        quat = np.zeros((n, 4))
        quat[:, 0] = 1.0
        return cls(time, joint_pos, joint_vel, np.zeros((n, 3)), quat, np.zeros((n, 3)), np.zeros((n, 3)))


@dataclass(frozen=True)
class PhaseMarker:
    """The robot entered phase ``name`` at ``time`` (seconds, same clock as the states)."""

    time: float
    name: str


@dataclass(frozen=True)
class ChannelInfo:
    """One MCAP channel as found in a file."""

    topic: str
    schema: str
    message_encoding: str
    messages: int

    def describe(self) -> str:
        return f"{self.topic} [{self.schema or 'no schema'}, {self.message_encoding}, {self.messages} msgs]"


@dataclass
class LogSummary:
    """What reading a log found and did; plain data so that an API can serialize it (``to_dict``)."""

    duration_s: float
    rate_hz: float
    samples: int
    joints_matched: list[str]
    extra_joints: list[str]
    channels_used: list[ChannelInfo]
    channels_found: list[ChannelInfo]
    encoding: str  # "json" | "ros2"
    source_rates_hz: dict[str, float] = field(default_factory=dict)  # topic -> median message rate
    has_base: bool = True
    phases: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    clock: str = "stamp"  # the times the streams were aligned on: "stamp" (the messages') or "log_time"
    truncated: bool = False  # the file was cut short (crash, power loss): read up to its last message
    #: time 0 of the resampled states on ``clock`` (ns): sample k is at t0_ns + k / rate_hz
    t0_ns: int = 0
    #: median (log time − stamp) of the reference stream when ``clock`` is "stamp", else 0: how to
    #: put a result on the recorder's timeline beside the logged messages
    log_time_offset_ns: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class RobotLog:
    """A robot log resampled to a uniform grid, joints in ``joint_names`` order."""

    joint_names: list[str]
    states: RobotStates
    phases: list[PhaseMarker] = field(default_factory=list)
    rate_hz: float = 0.0
    has_base: bool = True  # False: the log had no odometry; base arrays are identity/zero
    frame_id: str = "world"
    child_frame_id: str = "base"
    summary: LogSummary | None = None

    def __len__(self) -> int:
        return len(self.states)

    @property
    def duration(self) -> float:
        return float(self.states.time[-1] - self.states.time[0]) if len(self) else 0.0
