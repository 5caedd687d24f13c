"""Rejected robot logs: each defect gives a LogFormatError (an InputError) that names the problem."""

from __future__ import annotations

import math

import pytest
from logs_fixtures import (
    NAMES,
    T0_NS,
    joint_msgs,
    json_mcap,
    make_log,
    mcap_bytes,
    odom_msgs,
    ros_joint_state,
    ros_mcap,
)
from mcap.writer import CompressionType

from prism_core.errors import InputError
from prism_core.logs import LogFormatError, read_mcap
from prism_core.logs import schema as S


def reject(data: bytes, **kw) -> str:
    with pytest.raises(LogFormatError) as info:
        read_mcap(data, **kw)
    return str(info.value)


def test_error_class_is_an_input_error() -> None:
    assert issubclass(LogFormatError, InputError)


@pytest.mark.parametrize(
    "data", [b"PK\x03\x04 a zip, not a log", b'{"name": []}', b"\x89PNG\r\n\x1a\n" + bytes(100)]
)
def test_not_mcap(data: bytes) -> None:
    assert "not an MCAP file" in reject(data)


def test_empty_file() -> None:
    assert "empty" in reject(b"")


def test_missing_file(tmp_path) -> None:
    assert "not found" in reject(str(tmp_path / "nope.mcap"))  # type: ignore[arg-type]


@pytest.mark.parametrize("encoding", ["json", "ros2"])
@pytest.mark.parametrize("keep", [0.3, 0.05])
def test_truncated_too_early(encoding: str, keep: float) -> None:
    # a log cut short is read up to its last message (test_logs_recovery), but this much is too little
    data = mcap_bytes(make_log(), encoding)
    msg = reject(data[: int(len(data) * keep)])
    assert "truncated" in msg or "cut short" in msg


def test_truncated_within_the_magic() -> None:
    assert "truncated" in reject(b"\x89MCA")


def test_corrupt_chunk_is_caught_by_its_checksum() -> None:
    data = bytearray(mcap_bytes(make_log(), "json"))
    data[len(data) // 3] ^= 0xFF  # inside the compressed chunk
    assert "corrupt" in reject(bytes(data))


def test_no_usable_channel_lists_what_was_found() -> None:
    data = json_mcap(
        {
            "/camera": ("foxglove.CompressedImage", [(T0_NS, {"format": "jpeg"})]),
            "/imu": ("sensor_msgs/msg/Imu", [(T0_NS, {"x": 1})]),
        }
    )
    msg = reject(data)
    assert msg.startswith("no usable channel")
    assert "/camera [foxglove.CompressedImage, json, 1 msgs]" in msg
    assert "/imu [sensor_msgs/msg/Imu, json, 1 msgs]" in msg
    assert S.JOINT_STATE in msg and S.ROS_JOINT_STATE in msg  # says what would have been usable


def test_joint_states_with_wrong_message_encoding_are_not_usable() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs())}, message_encoding="protobuf")
    assert "/joint_states [prism.JointState, protobuf, 60 msgs]" in reject(data)


def test_empty_mcap_says_so() -> None:
    assert "found: no channels at all" in reject(json_mcap({}))


def test_missing_base_when_required() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs())})
    msg = reject(data, require_base=True)
    assert "no odometry" in msg and "/joint_states [prism.JointState" in msg


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_missing_joints_are_named(encoding: str) -> None:
    data = mcap_bytes(make_log(), encoding)
    msg = reject(data, joint_names=["hip_a", "left_elbow", "knee_b", "neck"])
    assert msg.startswith("missing joints: the log lacks left_elbow, neck")
    assert ", ".join(NAMES) in msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_or_inf_joint_values(bad: float) -> None:
    msgs = joint_msgs()
    msgs[9][1]["position"][1] = bad
    msg = reject(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))
    assert msg.startswith("NaN or infinite value on /joint_states: position of 'knee_b' in message 9")


def test_nan_in_ros_odometry() -> None:
    msgs = []
    for i in range(40):
        t = T0_NS + i * 20_000_000
        head = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "world"}
        msgs.append(("/joint_states", S.ROS_JOINT_STATE, t, ros_joint_state(t, ["a"], [0.0], [0.0])))
        pose = {"position": {"x": 0.0, "y": 0.0, "z": math.nan if i == 5 else 0.8}, "orientation": {"w": 1.0}}
        odom = {"header": head, "child_frame_id": "base", "pose": {"pose": pose}, "twist": {"twist": {}}}
        msgs.append(("/odom", S.ROS_ODOMETRY, t, odom))
    msg = reject(ros_mcap(msgs))
    assert msg.startswith("NaN or infinite value on /odom: position of 'z' in message 5")


def test_huge_json_number_is_an_infinity() -> None:
    msgs = joint_msgs()
    msgs[3] = (msgs[3][0], b'{"name": ["a"], "position": [1e400]}')
    assert "NaN or infinite value" in reject(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))


def test_too_short() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=10))})  # 0.18 s at 50 Hz
    assert reject(data).startswith("log too short: joint states and base data overlap for 0.180 s")


def test_single_message_is_too_short() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=1))})
    assert "too short: /joint_states has 1 message" in reject(data)


def test_streams_that_do_not_overlap_say_their_clocks_differ() -> None:
    late_odom = [(t + 5 * 10**9, {**m, "stamp_ns": t + 5 * 10**9}) for t, m in odom_msgs()]
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs()), "/odom": (S.ODOMETRY, late_odom)})
    msg = reject(data)
    assert msg.startswith("log too short: joint states and base data do not overlap in time")
    assert "/joint_states 1700000000.000–1700000001.180 s, /odom 1700000005.000–1700000006.180 s" in msg
    assert "their clocks differ" in msg


def test_streams_that_overlap_too_little() -> None:
    late_odom = [(t + 10**9, {**m, "stamp_ns": t + 10**9}) for t, m in odom_msgs()]  # 0.18 s in common
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs()), "/odom": (S.ODOMETRY, late_odom)})
    assert reject(data).startswith("log too short: joint states and base data overlap for 0.180 s")


def test_gap_in_a_stream() -> None:
    msgs = joint_msgs(n=100)
    msgs = msgs[:30] + [(t + 2 * 10**9, {**m, "stamp_ns": t + 2 * 10**9}) for t, m in msgs[30:]]
    assert "/joint_states has a 2.020 s gap after message 29" in reject(
        json_mcap({"/joint_states": (S.JOINT_STATE, msgs)})
    )


@pytest.mark.parametrize(
    ("payload", "expect"),
    [
        (b"not json", "message 4 cannot be decoded as prism.JointState (json)"),
        (b"[1, 2]", "expected a JSON object"),
        (b'{"name": "hip_a", "position": [1]}', "'name' must be a list of joint names"),
        (b'{"name": ["a", "b"], "position": [1]}', "2 joint names but 1 positions"),
        (b'{"name": ["a"], "position": [true]}', "position[0] must be a number, got bool"),
        (b'{"name": ["a", "a"], "position": [1, 2]}', "joint names repeat"),
        (b'{"name": ["a"], "position": [1], "stamp_ns": -5}', "stamp_ns must be a non-negative integer"),
    ],
)
def test_malformed_json_messages(payload: bytes, expect: str) -> None:
    msgs = joint_msgs()
    msgs[4] = (msgs[4][0], payload)
    assert expect in reject(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))


def test_zero_quaternion() -> None:
    odom = odom_msgs()
    odom[7][1]["orientation"] = {"w": 0.0, "x": 0.0, "y": 0.0, "z": 0.0}
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs()), "/odom": (S.ODOMETRY, odom)})
    assert "/odom: message 7 has a zero-length orientation quaternion" in reject(data)


def test_bad_twist_frame() -> None:
    odom = odom_msgs()
    odom[2][1]["twist_frame"] = "odom"
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs()), "/odom": (S.ODOMETRY, odom)})
    assert "twist_frame must be 'body' or 'world'" in reject(data)


def test_unparseable_ros_schema() -> None:
    import io

    from mcap.writer import Writer

    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.NONE)
    w.start()
    sid = w.register_schema(S.ROS_JOINT_STATE, "ros2msg", b"this is {not} a msg definition ###")
    cid = w.register_channel("/joint_states", "cdr", sid)
    w.add_message(cid, log_time=1, publish_time=1, data=b"\x00\x01\x00\x00")
    w.finish()
    assert "schema 'sensor_msgs/msg/JointState' is not a ROS 2 message definition" in reject(buf.getvalue())


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4])
def test_other_compressions_read(compression: CompressionType) -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs())}, compression=compression)
    assert len(read_mcap(data)) == 60


def test_unknown_phase_is_rejected_on_import() -> None:
    from prism_core.logs.adapters import phase_codes
    from prism_core.logs.model import PhaseMarker

    with pytest.raises(LogFormatError, match="phase markers dance are not phases of this scenario"):
        phase_codes(["walk", "reach"], [PhaseMarker(0.0, "dance")], __import__("numpy").zeros(3))


def test_implausible_rate_is_refused_before_allocating() -> None:
    msgs = [(T0_NS + i, {"name": ["a"], "position": [0.0], "stamp_ns": T0_NS + i}) for i in range(3)]
    msgs.append((T0_NS + 2 * 10**9, {"name": ["a"], "position": [0.0], "stamp_ns": T0_NS + 2 * 10**9}))
    msg = reject(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}), max_gap=None)
    assert msg.startswith("log too long") and "1e+09 Hz" in msg


@pytest.mark.parametrize(
    ("rate", "expect"), [(0.0, "positive"), (-5.0, "positive"), (2000.0, "at most 1000 Hz")]
)
def test_rate_out_of_bounds(rate: float, expect: str) -> None:
    assert expect in reject(json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs())}), rate_hz=rate)


def test_sample_limit() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=100))})  # 1.98 s at 50 Hz
    msg = reject(data, rate_hz=50.0, sample_limit=50)
    assert msg.startswith("log too long: 2.0 s at 50 Hz would be 100 samples (at most 50)")


def test_empty_joint_list_is_refused() -> None:
    assert "joint_names is empty" in reject(
        json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs())}), joint_names=[]
    )
