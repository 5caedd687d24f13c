"""A topic is one stream whatever channels declare it, and a channel's own message definition
decides how its bytes are read (prism_core/logs/sink.py, msgdef.py). Each of these read wrong or
was accepted on the code before."""

from __future__ import annotations

import io
import itertools
import math
from typing import Any

import numpy as np
import pytest
from logs_fixtures import T0_NS, ros_joint_state
from mcap.writer import Writer
from mcap_ros2._dynamic import serialize_dynamic

from prism_core.logs import LogFormatError, read_mcap
from prism_core.logs import schema as S
from prism_core.logs.cdr_fast import JOINT_FIELDS
from prism_core.logs.msgdef import check_definition

JS, ODOM = S.ROS_JOINT_STATE, S.ROS_ODOMETRY
VELOCITY_FIRST = S.ROS_MSGDEFS[JS].replace(
    "float64[] position\nfloat64[] velocity\n", "float64[] velocity\nfloat64[] position\n"
)


class _File:
    """An MCAP file written channel by channel, as a recorder would."""

    def __init__(self) -> None:
        self.buf = io.BytesIO()
        self.w = Writer(self.buf, chunk_size=2048)
        self.w.start(profile="ros2", library="test")

    def channel(self, topic: str, typ: str, msgdef: str, **meta: str) -> tuple[int, Any]:
        sid = self.w.register_schema(typ, "ros2msg", msgdef.encode())
        return self.w.register_channel(topic, "cdr", sid, meta), serialize_dynamic(typ, msgdef)[typ]

    def add(self, ch: tuple[int, Any], t: int, msg: dict[str, Any]) -> None:
        self.w.add_message(ch[0], log_time=t, publish_time=t, data=ch[1](msg))

    def done(self) -> bytes:
        self.w.finish()
        return self.buf.getvalue()


def _t(i: int, rate: float = 100.0) -> int:
    return T0_NS + round(i * 1e9 / rate)


def _odom(t: int, x: float, frame: str = "odom") -> dict[str, Any]:
    return {
        "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": frame},
        "child_frame_id": "pelvis",
        "pose": {
            "pose": {
                "position": {"x": x, "y": 0.0, "z": 0.8},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {"linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
            "covariance": [0.0] * 36,
        },
    }


def test_two_publishers_of_different_joints_on_one_topic_are_both_read() -> None:
    # the legs' and the arms' drivers publish on /joint_states, each under a channel of its own
    f = _File()
    legs = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS], node="legs")
    arms = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS], node="arms")
    for i in range(100):
        f.add(legs, _t(i), ros_joint_state(_t(i), ["hip", "knee"], [0.01 * i, 1.0], [1.0, 0.0]))
        f.add(arms, _t(i), ros_joint_state(_t(i), ["elbow"], [-0.02 * i], [-2.0]))
    back = read_mcap(f.done(), rate_hz=100.0)
    assert back.joint_names == ["hip", "knee", "elbow"]
    np.testing.assert_allclose(back.states.joint_pos[:, 0], 0.01 * np.arange(100), atol=1e-12)
    np.testing.assert_allclose(back.states.joint_pos[:, 2], -0.02 * np.arange(100), atol=1e-12)
    assert back.summary is not None
    assert any("declared by 2 channels" in n for n in back.summary.notes), back.summary.notes


def test_odometry_re_declared_mid_file_keeps_every_message() -> None:
    f = _File()
    joints = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS])
    odom = f.channel("/odom", ODOM, S.ROS_MSGDEFS[ODOM])
    for i in range(200):
        if i == 100:  # the odometry node restarts: a second channel on /odom
            odom = f.channel("/odom", ODOM, S.ROS_MSGDEFS[ODOM])
        f.add(joints, _t(i), ros_joint_state(_t(i), ["a"], [0.0], [0.0]))
        f.add(odom, _t(i), _odom(_t(i), 0.005 * i))
    back = read_mcap(f.done(), rate_hz=100.0, require_base=True)
    assert len(back.states) == 200
    np.testing.assert_allclose(back.states.base_pos[:, 0], 0.005 * np.arange(200), atol=1e-12)


def test_channels_of_one_topic_in_different_frames_are_refused() -> None:
    f = _File()
    joints = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS])
    a = f.channel("/odom", ODOM, S.ROS_MSGDEFS[ODOM])
    b = f.channel("/odom", ODOM, S.ROS_MSGDEFS[ODOM])
    for i in range(100):
        f.add(joints, _t(i), ros_joint_state(_t(i), ["a"], [0.0], [0.0]))
        f.add(a if i < 50 else b, _t(i), _odom(_t(i), 0.0, "odom" if i < 50 else "map"))
    with pytest.raises(LogFormatError, match="different frames"):
        read_mcap(f.done(), rate_hz=100.0)


def test_messages_are_numbered_in_file_order_across_the_topics_channels() -> None:
    f = _File()
    a = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS], qos="reliable")
    b = f.channel("/joint_states", JS, S.ROS_MSGDEFS[JS], qos="best_effort")
    for i in range(100):
        x = math.nan if i == 57 else 0.0
        f.add(a if i % 2 else b, _t(i), ros_joint_state(_t(i), ["a"], [x], [0.0]))
    with pytest.raises(LogFormatError, match=r"position of 'a' in message 57\b"):
        read_mcap(f.done(), rate_hz=100.0)


def test_a_definition_in_another_order_is_read_by_it_even_when_the_first_message_agrees() -> None:
    # at rest the first message's position and velocity are both zero: decoded with the standard
    # layout it looks right, so agreeing on one sample message proves nothing about the others
    f = _File()
    ch = f.channel("/joint_states", JS, VELOCITY_FIRST)
    for i in range(100):
        pos, vel = (0.0, 0.0) if i == 0 else (0.3 + 0.001 * i, -1.0)
        f.add(ch, _t(i), ros_joint_state(_t(i), ["a"], [pos], [vel]))
    back = read_mcap(f.done(), rate_hz=100.0)
    np.testing.assert_allclose(back.states.joint_pos[1:, 0], 0.3 + 0.001 * np.arange(1, 100), atol=1e-12)
    np.testing.assert_allclose(back.states.joint_vel[1:, 0], -1.0, atol=1e-12)


def test_the_fast_readers_take_only_definitions_proven_to_read_alike() -> None:
    commented = (
        "# the state of a set of joints\nstd_msgs/Header header  # stamp\n\nstring[] name\n"
        "float64[] position  # rad\nfloat64[] velocity\nfloat64[] effort\nint32 SOME_CONSTANT=3\n"
        + S.ROS_MSGDEFS[JS].split("\n", 5)[5]
    )
    assert check_definition("/j", JS, S.ROS_MSGDEFS[JS].encode()) == JOINT_FIELDS
    assert check_definition("/j", JS, commented.encode()) == JOINT_FIELDS  # comments and constants
    # the same fields in another order: read in that order
    assert check_definition("/j", JS, VELOCITY_FIRST.encode()) == ("name", "velocity", "position", "effort")
    float32 = S.ROS_MSGDEFS[JS].replace("float64[] position", "float32[] position")
    assert check_definition("/j", JS, float32.encode()) is None  # read, but by the generic decoder
    extra = S.ROS_MSGDEFS[JS].replace("float64[] effort\n", "float64[] effort\nfloat64[] temperature\n")
    assert check_definition("/j", JS, extra.encode()) is None
    header_last = (
        S.ROS_MSGDEFS[JS]
        .replace("std_msgs/Header header\n", "")
        .replace("float64[] effort\n", "float64[] effort\nstd_msgs/Header header\n", 1)
    )
    assert check_definition("/j", JS, header_last.encode()) is None  # the stamp is not where it reads it
    assert check_definition("/o", ODOM, S.ROS_MSGDEFS[ODOM].encode()) == ()
    with pytest.raises(LogFormatError, match=r"no field 'name' of a list of strings \(it is string\)"):
        check_definition("/j", JS, S.ROS_MSGDEFS[JS].replace("string[] name", "string name").encode())
    with pytest.raises(LogFormatError, match=r"not a ROS 2 message definition \(the schema record is empty"):
        check_definition("/j", JS, b"  \n")


@pytest.mark.parametrize("order", list(itertools.permutations(JOINT_FIELDS)))
def test_joint_states_defined_in_any_field_order_are_read_exactly(order) -> None:
    fields = {n: t for t, n in (line.split() for line in S.ROS_MSGDEFS[JS].split("\n", 5)[1:5])}
    body = "".join(f"{fields[n]} {n}\n" for n in order)
    definition = "std_msgs/Header header\n" + body + S.ROS_MSGDEFS[JS].split("\n", 5)[5]
    f = _File()
    ch = f.channel("/joint_states", JS, definition)
    for i in range(60):
        f.add(ch, _t(i), ros_joint_state(_t(i), ["a", "b"], [0.01 * i, -0.02 * i], [1.0, -2.0]))
    back = read_mcap(f.done(), rate_hz=100.0)
    np.testing.assert_allclose(back.states.joint_pos[:, 0], 0.01 * np.arange(60), atol=1e-12)
    np.testing.assert_allclose(back.states.joint_pos[:, 1], -0.02 * np.arange(60), atol=1e-12)
    np.testing.assert_allclose(back.states.joint_vel, [[1.0, -2.0]] * 60, atol=1e-12)


def test_a_schema_record_far_larger_than_any_definition_is_refused() -> None:
    huge = S.ROS_MSGDEFS[JS] + "# " + "x" * (300 * 1024) + "\n"
    with pytest.raises(LogFormatError, match=r"is not a ROS 2 message definition \(it is \d+ bytes"):
        check_definition("/j", JS, huge.encode())
