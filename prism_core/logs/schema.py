"""The message schemas PRISM reads and writes, for both MCAP encodings.

JSON encoding (``message_encoding = "json"``, schema encoding ``"jsonschema"``; each schema record
holds the JSON Schema below). Channels are recognised by *schema name*, topics are free:

``prism.JointState`` (topic ``/joint_states``)
    ``{"stamp_ns": int?, "name": [str], "position": [float], "velocity": [float]?}``;
    ``position[i]`` / ``velocity[i]`` belong to ``name[i]`` (rad, rad/s; m, m/s for prismatic
    joints). Without ``velocity`` (or with an empty one) velocities are finite differences.
``prism.Odometry`` (topic ``/odom``)
    ``{"stamp_ns": int?, "frame_id": str?, "child_frame_id": str?,
    "position": {"x","y","z"}, "orientation": {"w","x","y","z"},
    "linear": {"x","y","z"}, "angular": {"x","y","z"}, "twist_frame": "body" | "world"?}``;
    the pose of the base in ``frame_id``; the twist in the base frame unless
    ``twist_frame = "world"`` (default ``"body"``, as in ``nav_msgs/msg/Odometry``).
``prism.Phase`` (topic ``/phase``), optional
    ``{"stamp_ns": int?, "phase": str}``: the robot enters ``phase`` at this time.

``stamp_ns`` is the measurement time in nanoseconds; without it the record's ``log_time`` is used.

ROS 2 encoding (``message_encoding = "cdr"``, schema encoding ``"ros2msg"``):
``sensor_msgs/msg/JointState``, ``nav_msgs/msg/Odometry`` (pose in ``header.frame_id``, twist in
``child_frame_id``) and, for phases, ``std_msgs/msg/String`` (``data`` = phase name). Times are
``header.stamp`` when set, else ``log_time``.
"""

from __future__ import annotations

import json
from typing import Any

JOINT_STATE = "prism.JointState"
ODOMETRY = "prism.Odometry"
PHASE = "prism.Phase"

ROS_JOINT_STATE = "sensor_msgs/msg/JointState"
ROS_ODOMETRY = "nav_msgs/msg/Odometry"
ROS_STRING = "std_msgs/msg/String"

TOPIC_JOINTS = "/joint_states"
TOPIC_ODOM = "/odom"
TOPIC_PHASE = "/phase"


def _vec(*keys: str) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": {k: {"type": "number"} for k in keys},
        "required": list(keys),
    }


_STAMP = {"type": "integer", "minimum": 0, "description": "measurement time, ns"}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    JOINT_STATE: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": JOINT_STATE,
        "type": "object",
        "properties": {
            "stamp_ns": _STAMP,
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
            "velocity": {"type": "array", "items": {"type": "number"}},
        },
        "required": ["name", "position"],
    },
    ODOMETRY: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": ODOMETRY,
        "type": "object",
        "properties": {
            "stamp_ns": _STAMP,
            "frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "position": _vec("x", "y", "z"),
            "orientation": _vec("w", "x", "y", "z"),
            "linear": _vec("x", "y", "z"),
            "angular": _vec("x", "y", "z"),
            "twist_frame": {"enum": ["body", "world"], "default": "body"},
        },
        "required": ["position", "orientation", "linear", "angular"],
    },
    PHASE: {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": PHASE,
        "type": "object",
        "properties": {"stamp_ns": _STAMP, "phase": {"type": "string"}},
        "required": ["phase"],
    },
}


def json_schema_bytes(name: str) -> bytes:
    return json.dumps(JSON_SCHEMAS[name], sort_keys=True).encode()


# ROS 2 message definitions in the concatenated form rosbag2 stores (main type, then each dependency)
_SEP = "=" * 80 + "\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"

ROS_MSGDEFS: dict[str, str] = {
    ROS_JOINT_STATE: (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
    ),
    ROS_ODOMETRY: (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
        + _SEP
        + "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance\n"
        + _SEP
        + "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
        + _SEP
        + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + _SEP
        + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
        + _SEP
        + "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance\n"
        + _SEP
        + "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"
        + _SEP
        + _VECTOR3
    ),
    ROS_STRING: "string data\n",
}
