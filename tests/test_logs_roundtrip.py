"""Writing and reading MCAP robot logs in both encodings: values, resampling, joint matching."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from logs_fixtures import (
    NAMES,
    T0_NS,
    YAW_RATE,
    analytic_states,
    joint_msgs,
    json_mcap,
    make_log,
    mcap_bytes,
    odom_msgs,
    ros_joint_state,
    ros_mcap,
)

from prism_core.logs import read_mcap, write_mcap
from prism_core.logs import schema as S
from prism_core.logs.resample import slerp

ENCODINGS = ("json", "ros2")


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_same_rate_roundtrip_is_exact(encoding: str) -> None:
    log = make_log()
    back = read_mcap(mcap_bytes(log, encoding))
    assert back.joint_names == list(NAMES)
    assert len(back) == len(log)
    for field in ("time", "joint_pos", "joint_vel", "base_pos", "base_quat", "base_linvel", "base_angvel"):
        np.testing.assert_allclose(getattr(back.states, field), getattr(log.states, field), atol=1e-9)
    assert back.phases == log.phases
    s = back.summary
    assert s is not None
    assert s.encoding == encoding
    assert s.samples == len(log) and s.rate_hz == pytest.approx(100.0)
    assert s.duration_s == pytest.approx(log.duration)
    assert [c.topic for c in s.channels_used] == [S.TOPIC_JOINTS, S.TOPIC_ODOM, S.TOPIC_PHASE]
    assert s.phases == ["walk", "reach"] and s.extra_joints == []


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_file_path_and_bytes_read_alike(encoding: str, tmp_path) -> None:
    log = make_log(n=80)
    path = tmp_path / f"run.{encoding}.mcap"
    write_mcap(log, path, encoding)
    a, b = read_mcap(path), read_mcap(path.read_bytes())
    np.testing.assert_array_equal(a.states.joint_pos, b.states.joint_pos)
    assert not list(tmp_path.glob("*.part"))  # the write is atomic


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_resampling_to_scenario_rate(encoding: str) -> None:
    log = make_log(n=301, rate=150.0)
    back = read_mcap(mcap_bytes(log, encoding), rate_hz=50.0)
    assert back.rate_hz == 50.0
    assert len(back) == 101  # 0 .. 2.0 s inclusive
    np.testing.assert_allclose(np.diff(back.states.time), 0.02, atol=1e-12)
    truth = analytic_states(back.states.time)
    # linear interpolation of a 150 Hz sine: error below h^2 |y''| / 8
    h = 1 / 150.0
    np.testing.assert_allclose(back.states.joint_pos, truth.joint_pos, atol=h * h * 3 / 8 + 1e-12)
    np.testing.assert_allclose(back.states.base_pos, truth.base_pos, atol=1e-9)  # linear: exact
    np.testing.assert_allclose(back.states.base_quat, truth.base_quat, atol=1e-9)  # constant-rate yaw: exact
    np.testing.assert_allclose(np.linalg.norm(back.states.base_quat, axis=1), 1.0, atol=1e-12)


def test_slerp_takes_the_short_way_and_keeps_unit_norm() -> None:
    t = np.array([0.0, 1.0])
    half = YAW_RATE  # rotation angle at t=1
    q = np.array(
        [[1.0, 0, 0, 0], [-np.cos(half / 2), 0, 0, -np.sin(half / 2)]]
    )  # same rotation, sign flipped
    mid = slerp(t, q, np.array([0.5]))[0]
    expect = np.array([np.cos(half / 4), 0, 0, np.sin(half / 4)])
    np.testing.assert_allclose(mid, expect, atol=1e-12)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_joints_matched_by_name_extra_reported(encoding: str) -> None:
    log = make_log(names=("z_extra", *NAMES, "another_extra"))
    back = read_mcap(mcap_bytes(log, encoding), joint_names=["ankle_c", "hip_a", "knee_b"])
    assert back.joint_names == ["ankle_c", "hip_a", "knee_b"]
    cols = [1 + NAMES.index(n) for n in back.joint_names]
    np.testing.assert_allclose(back.states.joint_pos, log.states.joint_pos[:, cols], atol=1e-12)
    assert back.summary is not None
    assert back.summary.joints_matched == ["ankle_c", "hip_a", "knee_b"]
    assert back.summary.extra_joints == ["z_extra", "another_extra"]


def test_missing_velocities_become_finite_differences() -> None:
    msgs = joint_msgs(n=50, rate=50.0)
    for _, m in msgs:
        del m["velocity"]
    back = read_mcap(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))
    np.testing.assert_allclose(back.states.joint_vel, 0.01 * 50.0, atol=1e-9)  # positions rise 0.01 per step
    assert back.summary is not None
    assert any("finite differences" in n for n in back.summary.notes)
    assert not back.has_base and not back.summary.has_base


def test_world_frame_twist_is_expressed_in_the_body_frame() -> None:
    odom = odom_msgs(n=50)
    yaw = np.pi / 2  # base turned 90 degrees: world +x is body -y
    for _, m in odom:
        m["orientation"] = {"w": np.cos(yaw / 2), "x": 0.0, "y": 0.0, "z": np.sin(yaw / 2)}
        m["linear"] = {"x": 1.0, "y": 0.0, "z": 0.0}
        m["twist_frame"] = "world"
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=50)), "/odom": (S.ODOMETRY, odom)})
    back = read_mcap(data)
    np.testing.assert_allclose(back.states.base_linvel, np.tile([0.0, -1.0, 0.0], (len(back), 1)), atol=1e-12)


def test_split_publishers_are_merged_and_streams_aligned() -> None:
    # legs at 100 Hz from 0 s, arm at 40 Hz from 0.1 s, odometry at 50 Hz: the grid is their overlap
    legs = [
        (T0_NS + i * 10_000_000, {"name": ["hip_a", "knee_b"], "position": [i * 0.01, 1.0]})
        for i in range(120)
    ]
    arm = [
        (T0_NS + 100_000_000 + i * 25_000_000, {"name": ["ankle_c"], "position": [0.2]}) for i in range(40)
    ]
    data = json_mcap(
        {
            "/joint_states": (S.JOINT_STATE, sorted(legs + arm, key=lambda m: m[0])),
            "/odom": (S.ODOMETRY, odom_msgs(n=60)),
        }
    )
    back = read_mcap(data, rate_hz=50.0)
    assert back.joint_names == ["hip_a", "knee_b", "ankle_c"]
    # overlap: arm 0.1 .. 1.075 s, legs 0 .. 1.19 s, odometry 0 .. 1.18 s
    assert back.duration == pytest.approx(0.96)
    np.testing.assert_allclose(back.states.joint_pos[:, 0], 0.1 + back.states.time, atol=1e-9)  # legs shifted
    np.testing.assert_allclose(back.states.joint_vel[:, 0], 1.0, atol=1e-9)


def test_ros_header_stamps_win_over_log_time() -> None:
    msgs = []
    for i in range(30):
        stamp = T0_NS + i * 20_000_000
        log_time = T0_NS + 5_000_000_000 + i * 37_000_000  # recorded late, jittery
        msgs.append(
            ("/joint_states", S.ROS_JOINT_STATE, log_time, ros_joint_state(stamp, ["a"], [i * 1.0], [50.0]))
        )
    back = read_mcap(ros_mcap(msgs))
    assert back.rate_hz == pytest.approx(50.0)
    np.testing.assert_allclose(back.states.joint_pos[:, 0], np.arange(30), atol=1e-9)


def test_other_channels_are_listed_but_not_used() -> None:
    data = json_mcap(
        {
            "/camera/meta": ("foxglove.CompressedImage", [(T0_NS, {"format": "jpeg"})]),
            "/joint_states": (S.JOINT_STATE, joint_msgs()),
            "/joint_states_filtered": (S.JOINT_STATE, joint_msgs(n=10)),
        }
    )
    back = read_mcap(data)
    s = back.summary
    assert s is not None
    assert [c.topic for c in s.channels_used] == ["/joint_states"]
    assert {c.topic for c in s.channels_found} == {"/camera/meta", "/joint_states", "/joint_states_filtered"}
    assert any("ignored /joint_states_filtered" in n for n in s.notes)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_writer_is_deterministic(encoding: str) -> None:
    log = make_log(n=30)
    assert mcap_bytes(log, encoding) == mcap_bytes(log, encoding)


def test_schemaless_json_on_standard_topics() -> None:

    from mcap.writer import Writer

    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    cid = w.register_channel("/joint_states", "json", 0)
    other = w.register_channel("/joints_raw", "json", 0)
    for t, m in joint_msgs():
        w.add_message(cid, log_time=t, publish_time=t, data=json.dumps(m).encode())
        w.add_message(other, log_time=t, publish_time=t, data=json.dumps(m).encode())
    w.finish()
    back = read_mcap(buf.getvalue())
    assert back.summary is not None
    assert [c.topic for c in back.summary.channels_used] == ["/joint_states"]
    assert back.joint_names == list(NAMES)


def test_rosbag2_style_schema_with_comments() -> None:
    # rosbag2 stores the .msg files verbatim, comments and constants included
    commented = (
        "# This is a message that holds data to describe the state of a set of torque controlled joints.\n"
        "std_msgs/Header header  # stamp of the measurement\n\nstring[] name\n"
        "float64[] position  # rad\nfloat64[] velocity\nfloat64[] effort\n"
        + S.ROS_MSGDEFS[S.ROS_JOINT_STATE].split("\n", 5)[5]
    )
    from mcap_ros2.writer import Writer as RosWriter

    buf = io.BytesIO()
    w = RosWriter(buf)
    schema = w.register_msgdef(S.ROS_JOINT_STATE, commented)
    for i in range(40):
        t = T0_NS + i * 20_000_000
        w.write_message(
            "/joint_states", schema, ros_joint_state(t, ["a", "b"], [i * 0.1, 1.0], [5.0, 0.0]), t, t
        )
    w.finish()
    back = read_mcap(buf.getvalue())
    np.testing.assert_allclose(back.states.joint_pos[:, 0], 0.1 * np.arange(40), atol=1e-12)
