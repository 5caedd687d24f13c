"""The fast CDR readers decode exactly what mcap_ros2's generic decoder does."""

from __future__ import annotations

import io

from hypothesis import given, settings
from hypothesis import strategies as st
from logs_fixtures import T0_NS, ros_joint_state, ros_mcap
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from prism_core.logs import cdr_fast
from prism_core.logs import schema as S

floats = st.floats(allow_nan=True, allow_infinity=True)
names = st.lists(st.text(min_size=0, max_size=12), max_size=6)


def _records(data: bytes):
    reader = make_reader(io.BytesIO(data))
    factory = DecoderFactory()
    for schema, channel, message in reader.iter_messages():
        yield message.data, factory.decoder_for(channel.message_encoding, schema)


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(names, st.data(), st.text(max_size=9))
def test_joint_state_matches_the_generic_decoder(joint_names: list[str], data, frame: str) -> None:
    n = len(joint_names)
    pos = data.draw(st.lists(floats, min_size=n, max_size=n))
    vel = data.draw(st.lists(floats, min_size=0, max_size=n))
    msg = ros_joint_state(T0_NS + 123, joint_names, pos, vel)
    msg["header"]["frame_id"] = frame  # shifts the alignment of everything after it
    for raw, generic in _records(ros_mcap([("/joint_states", S.ROS_JOINT_STATE, T0_NS, msg)])):
        fast = cdr_fast.joint_state(raw)
        assert fast is not None
        assert cdr_fast.same_message(fast, generic(raw))
        assert fast["name"] == joint_names


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(st.lists(floats, min_size=13, max_size=13), st.text(max_size=9), st.text(max_size=9))
def test_odometry_matches_the_generic_decoder(v: list[float], frame: str, child: str) -> None:
    msg = {
        "header": {"stamp": {"sec": 5, "nanosec": 7}, "frame_id": frame},
        "child_frame_id": child,
        "pose": {
            "pose": {
                "position": dict(zip("xyz", v[0:3], strict=True)),
                "orientation": dict(zip("xyzw", v[3:7], strict=True)),
            },
            "covariance": [float(i) for i in range(36)],
        },
        "twist": {
            "twist": {
                "linear": dict(zip("xyz", v[7:10], strict=True)),
                "angular": dict(zip("xyz", v[10:13], strict=True)),
            },
            "covariance": [0.5] * 36,
        },
    }
    for raw, generic in _records(ros_mcap([("/odom", S.ROS_ODOMETRY, T0_NS, msg)])):
        fast = cdr_fast.odometry(raw)
        assert fast is not None
        assert cdr_fast.same_message(fast, generic(raw))


def test_fast_reader_refuses_other_layouts() -> None:
    assert cdr_fast.joint_state(b"\x00\x00\x00\x00" + bytes(40)) is None  # big-endian: generic path
    assert cdr_fast.joint_state(b"\x00\x01\x00\x00" + b"\xff" * 40) is None  # absurd lengths
    assert cdr_fast.odometry(b"\x00\x01\x00\x00" + bytes(12)) is None  # too short
