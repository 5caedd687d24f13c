"""Logs as real recorders leave them: cut short, out of order, sim time from 0, clocks that differ,
headers never filled. Each is read (with a note saying what was done) or refused with a reason."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from logs_fixtures import (
    T0_NS,
    joint_msgs,
    json_mcap,
    make_log,
    mcap_bytes,
    odom_msgs,
    ros_joint_state,
    ros_mcap,
)
from mcap.writer import CompressionType, Writer

from prism_core.logs import LogFormatError, read_mcap
from prism_core.logs import reader as R
from prism_core.logs import schema as S
from prism_core.logs.grid import Grid

ENCODINGS = ("json", "ros2")


def _ros_odom(t: int, stamp: int, x: float) -> tuple[str, str, int, dict]:
    head = {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "world"}
    pose = {
        "position": {"x": x, "y": 0.0, "z": 0.78},
        "orientation": {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0},
    }
    twist = {"linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
    msg = {
        "header": head,
        "child_frame_id": "pelvis",
        "pose": {"pose": pose, "covariance": [0.0] * 36},
        "twist": {"twist": twist, "covariance": [0.0] * 36},
    }
    return ("/odom", S.ROS_ODOMETRY, t, msg)


# ---------------------------------------------------------------- cut short


@pytest.mark.parametrize("encoding", ENCODINGS)
@pytest.mark.parametrize("keep", [0.9, 0.6])
def test_truncated_log_is_read_up_to_its_last_message(encoding: str, keep: float) -> None:
    log = make_log(n=400, rate=100.0)
    data = mcap_bytes(log, encoding)
    full = read_mcap(data)
    cut = read_mcap(data[: int(len(data) * keep)])
    s = cut.summary
    assert s is not None and s.truncated and not full.summary.truncated
    assert any(
        n.startswith("<bytes> is truncated: it ends after") and "last readable message" in n for n in s.notes
    )
    assert 0.5 < cut.duration <= full.duration
    k = len(cut)
    np.testing.assert_allclose(cut.states.joint_pos, full.states.joint_pos[:k], atol=1e-12)
    np.testing.assert_allclose(cut.states.base_pos, full.states.base_pos[:k], atol=1e-12)


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.ZSTD, CompressionType.LZ4])
def test_the_partly_written_last_chunk_is_salvaged(compression: CompressionType) -> None:
    # one big chunk: a cut through it would lose everything without reading the chunk's prefix
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=64 * 2**20, compression=compression)
    w.start()
    sid = w.register_schema(S.JOINT_STATE, "jsonschema", S.json_schema_bytes(S.JOINT_STATE))
    cid = w.register_channel("/joint_states", "json", sid)
    rng = np.random.default_rng(0)
    for t, m in joint_msgs(n=3000, rate=500.0):  # noisy values: compressed, the chunk is still large
        m["position"] = rng.normal(size=3).tolist()
        w.add_message(cid, log_time=t, publish_time=t, data=json.dumps(m).encode())
    w.finish()
    data = buf.getvalue()
    cut = read_mcap(data[: len(data) // 2])
    note = next(n for n in cut.summary.notes if "truncated" in n)
    assert "from the partly written last chunk" in note
    assert cut.duration > 1.0


def test_truncated_and_too_short_says_it_was_cut() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=400))}, chunk_size=2048)
    with pytest.raises(LogFormatError, match=r"log too short: .* \(the file was cut short\)"):
        read_mcap(data[: len(data) // 20])


def test_a_cut_before_any_message_is_refused() -> None:
    data = mcap_bytes(make_log(), "json")
    with pytest.raises(LogFormatError, match="is truncated: it ends after 40 bytes without the MCAP footer"):
        read_mcap(data[:40])


# ---------------------------------------------------------------- order


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_messages_out_of_file_order_are_sorted_by_time(encoding: str) -> None:
    rng = np.random.default_rng(3)
    order = np.argsort(np.arange(60) + rng.uniform(0, 4, 60))  # each message moves by a few places
    if encoding == "json":
        msgs = joint_msgs(n=60)
        data = json_mcap({"/joint_states": (S.JOINT_STATE, [msgs[i] for i in order])})
        ref = json_mcap({"/joint_states": (S.JOINT_STATE, msgs)})
    else:
        msgs = [
            (
                "/joint_states",
                S.ROS_JOINT_STATE,
                T0_NS + i * 20_000_000,
                ros_joint_state(T0_NS + i * 20_000_000, ["a"], [0.01 * i], [0.5]),
            )
            for i in range(60)
        ]
        data, ref = ros_mcap([msgs[i] for i in order]), ros_mcap(msgs)
    back, expect = read_mcap(data), read_mcap(ref)
    np.testing.assert_array_equal(back.states.joint_pos, expect.states.joint_pos)
    assert any("out of time order in the file; sorted" in n for n in back.summary.notes)


def test_a_repeated_stamp_keeps_the_last_message() -> None:
    msgs = joint_msgs(n=60)
    t, m = msgs[17]
    msgs.insert(18, (t, {**m, "position": [9.0, 9.0, 9.0]}))  # same stamp, written later
    back = read_mcap(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))
    k = int(np.argmin(np.abs(back.states.time - 17 / 50)))
    assert back.states.joint_pos[k, 0] == 9.0
    assert any("repeat an earlier message's time; the last is used" in n for n in back.summary.notes)


# ---------------------------------------------------------------- clocks


def test_sim_time_from_zero_is_a_clock() -> None:
    # sim time: the first stamps are 0 s; the recorder's log times are wall time
    msgs = []
    for i in range(60):
        stamp, wall = i * 20_000_000, T0_NS + 3 * 10**9 + i * 21_000_000
        msgs.append(
            ("/joint_states", S.ROS_JOINT_STATE, wall, ros_joint_state(stamp, ["a"], [0.01 * i], [0.5]))
        )
        msgs.append(_ros_odom(wall, stamp, 0.01 * i))
    back = read_mcap(ros_mcap(msgs))
    assert back.summary.clock == "stamp" and back.duration == pytest.approx(59 * 0.02)
    np.testing.assert_allclose(back.states.joint_pos[:, 0], 0.5 * back.states.time, atol=1e-9)


def test_stamps_on_different_clocks_fall_back_to_the_log_times() -> None:
    # joints stamped in sim time, odometry in wall time: no common interval; the recorder's times agree
    msgs = []
    for i in range(60):
        wall = T0_NS + i * 20_000_000
        msgs.append(
            (
                "/joint_states",
                S.ROS_JOINT_STATE,
                wall,
                ros_joint_state(i * 20_000_000, ["a"], [0.01 * i], [0.5]),
            )
        )
        msgs.append(_ros_odom(wall, wall, 0.01 * i))
    back = read_mcap(ros_mcap(msgs))
    assert back.summary.clock == "log_time" and back.duration == pytest.approx(59 * 0.02)
    assert any("their clocks differ" in n for n in back.summary.notes)


def test_headers_left_at_zero_are_moved_onto_the_stamp_clock() -> None:
    # odometry whose publisher never fills header.stamp; joints stamped 5 s before they were logged
    msgs = []
    for i in range(60):
        wall = T0_NS + 5 * 10**9 + i * 20_000_000
        msgs.append(
            (
                "/joint_states",
                S.ROS_JOINT_STATE,
                wall,
                ros_joint_state(wall - 5 * 10**9, ["a"], [0.01 * i], [0.5]),
            )
        )
        msgs.append(_ros_odom(wall, 0, 0.01 * i))
    back = read_mcap(ros_mcap(msgs))
    assert back.summary.clock == "stamp" and back.duration == pytest.approx(59 * 0.02)
    np.testing.assert_allclose(back.states.base_pos[:, 0], 0.5 * back.states.time, atol=1e-9)
    assert any(n.startswith("/odom: its messages carry no usable stamps") for n in back.summary.notes)


def test_json_without_stamps_uses_log_times() -> None:
    msgs = joint_msgs(n=60, stamp=False)
    back = read_mcap(json_mcap({"/joint_states": (S.JOINT_STATE, msgs)}))
    assert back.summary.clock == "log_time" and len(back) == 60


# ---------------------------------------------------------------- reading only what the grid reads


def _jittery_json(n: int, rate: float, seed: int, velocity: bool = True) -> bytes:
    rng = np.random.default_rng(seed)
    t = T0_NS + np.round((np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 1e9 / rate).astype(np.int64)
    joints, odom = [], []
    for i, ti in enumerate(t.tolist()):
        m = {"stamp_ns": ti, "name": ["a", "b"], "position": [math.sin(i / 40), 0.1 * i]}
        if velocity:
            m["velocity"] = [math.cos(i / 40), 0.1]
        joints.append((ti + int(rng.integers(0, 3_000_000)), m))
        odom.append(
            (ti, {**odom_msgs(1)[0][1], "stamp_ns": ti, "position": {"x": 0.001 * i, "y": 0.0, "z": 0.78}})
        )
    order = np.argsort(np.arange(n) + rng.uniform(0, 3, n))  # and a little out of order
    return json_mcap(
        {
            "/joint_states": (S.JOINT_STATE, [joints[i] for i in order]),
            "/odom": (S.ODOMETRY, [odom[i] for i in order]),
        },
        chunk_size=4096,
    )


def _both(data: bytes, rate: float) -> tuple:
    args = R._Args(None, rate, True, 0.5, 1.0, None, R.DEFAULT_LIMITS)
    return R._read(data, args, Grid(rate)), R._read(data, args, None)


@pytest.mark.parametrize(("seed", "rate"), [(0, 50.0), (1, 30.0), (2, 7.0)])
def test_reading_only_the_grids_messages_changes_nothing(seed: int, rate: float) -> None:
    lazy, full = _both(_jittery_json(1200, 500.0, seed), rate)
    for f in ("time", "joint_pos", "joint_vel", "base_pos", "base_quat", "base_linvel", "base_angvel"):
        np.testing.assert_array_equal(getattr(lazy.states, f), getattr(full.states, f), err_msg=f)
    assert lazy.summary.notes == full.summary.notes
    assert lazy.summary.source_rates_hz == full.summary.source_rates_hz


def test_without_velocities_every_message_is_read() -> None:
    lazy, full = _both(_jittery_json(600, 500.0, 4, velocity=False), 50.0)
    np.testing.assert_array_equal(lazy.states.joint_vel, full.states.joint_vel)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_a_nan_where_the_grid_does_not_read_is_still_refused(encoding: str) -> None:
    n, k = 500, 203  # 500 Hz read at 50 Hz: message 203 lies between grid instants
    if encoding == "json":
        msgs = joint_msgs(n=n, rate=500.0)
        msgs[k][1]["position"][1] = math.nan
        data = json_mcap({"/joint_states": (S.JOINT_STATE, msgs)})
    else:
        msgs = []
        for i in range(n):
            t = T0_NS + i * 2_000_000
            msgs.append(
                (
                    "/joint_states",
                    S.ROS_JOINT_STATE,
                    t,
                    ros_joint_state(t, ["a", "b"], [0.0, math.nan if i == k else 1.0], [0.0, 0.0]),
                )
            )
        data = ros_mcap(msgs)
    with pytest.raises(
        LogFormatError, match=f"NaN or infinite value on /joint_states: position of '.*' in message {k}"
    ):
        read_mcap(data, rate_hz=50.0)
