"""MCAP robot-log fixtures made in the tests: analytic logs, and hand-built files with defects."""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from prism_core.logs import PhaseMarker, RobotLog, RobotStates, write_mcap
from prism_core.logs import schema as S

NAMES = ("hip_a", "knee_b", "ankle_c")
YAW_RATE = 0.5  # rad/s about z, constant: slerp reproduces it exactly
T0_NS = 1_700_000_000 * 10**9


def analytic_states(t: np.ndarray, n_joints: int = 3) -> RobotStates:
    k = np.arange(1, n_joints + 1)
    jp = np.sin(np.outer(t, k)) / k
    jv = np.cos(np.outer(t, k))
    yaw = YAW_RATE * t
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    pos = np.stack([0.3 * t, 0.1 * t, 0.78 + 0 * t], axis=1)
    lin_body = np.tile([0.3, 0.0, 0.0], (len(t), 1))
    ang_body = np.tile([0.0, 0.0, YAW_RATE], (len(t), 1))
    return RobotStates(t, jp, jv, pos, quat, lin_body, ang_body)


def make_log(
    n: int = 120, rate: float = 100.0, names: tuple[str, ...] = NAMES, base: bool = True, phases: bool = True
) -> RobotLog:
    t = np.arange(n) / rate
    st = analytic_states(t, len(names))
    if not base:
        st = RobotStates.fixed_base(t, st.joint_pos, st.joint_vel)
    marks = [PhaseMarker(0.0, "walk"), PhaseMarker(round(t[n // 2], 6), "reach")] if phases else []
    return RobotLog(list(names), st, marks, rate, has_base=base)


def mcap_bytes(log: RobotLog, encoding: str) -> bytes:
    buf = io.BytesIO()
    write_mcap(log, buf, encoding)
    return buf.getvalue()


def json_mcap(
    channels: dict[str, tuple[str, list[tuple[int, Any]]]],
    *,
    message_encoding: str = "json",
    compression: CompressionType = CompressionType.ZSTD,
    crcs: bool = True,
    chunk_size: int = 1024 * 1024,
) -> bytes:
    """topic -> (schema name, [(log_time_ns, message object or raw bytes)]), written as given."""
    buf = io.BytesIO()
    w = Writer(buf, compression=compression, enable_crcs=crcs, chunk_size=chunk_size)
    w.start()
    for topic, (schema_name, msgs) in channels.items():
        data = json.dumps(S.JSON_SCHEMAS.get(schema_name, {"type": "object"})).encode()
        sid = w.register_schema(schema_name, "jsonschema", data)
        cid = w.register_channel(topic, message_encoding, sid)
        for t, m in msgs:
            raw = m if isinstance(m, bytes) else json.dumps(m).encode()
            w.add_message(cid, log_time=t, publish_time=t, data=raw)
    w.finish()
    return buf.getvalue()


def joint_msgs(
    n: int = 60, rate: float = 50.0, names: tuple[str, ...] = NAMES, stamp: bool = True
) -> list[tuple[int, dict[str, Any]]]:
    out = []
    for i in range(n):
        t = T0_NS + round(i * 1e9 / rate)
        m: dict[str, Any] = {
            "name": list(names),
            "position": [0.01 * i] * len(names),
            "velocity": [0.5] * len(names),
        }
        if stamp:
            m["stamp_ns"] = t
        out.append((t, m))
    return out


def odom_msgs(n: int = 60, rate: float = 50.0) -> list[tuple[int, dict[str, Any]]]:
    out = []
    for i in range(n):
        t = T0_NS + round(i * 1e9 / rate)
        out.append(
            (
                t,
                {
                    "stamp_ns": t,
                    "position": {"x": 0.01 * i, "y": 0.0, "z": 0.78},
                    "orientation": {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0},
                    "linear": {"x": 0.5, "y": 0.0, "z": 0.0},
                    "angular": {"x": 0.0, "y": 0.0, "z": 0.0},
                },
            )
        )
    return out


def ros_mcap(
    messages: list[tuple[str, str, int, dict[str, Any]]],
    compression: CompressionType = CompressionType.ZSTD,
    crcs: bool = True,
) -> bytes:
    """[(topic, ROS type, log_time_ns, message dict)] written with mcap_ros2 as given."""
    from mcap_ros2.writer import Writer as RosWriter

    buf = io.BytesIO()
    w = RosWriter(buf, compression=compression, enable_crcs=crcs)
    schemas = {}
    for topic, typ, t, msg in messages:
        if typ not in schemas:
            schemas[typ] = w.register_msgdef(typ, S.ROS_MSGDEFS[typ])
        w.write_message(topic, schemas[typ], msg, log_time=t, publish_time=t)
    w.finish()
    return buf.getvalue()


def ros_joint_state(t: int, names: list[str], pos: list[float], vel: list[float]) -> dict[str, Any]:
    return {
        "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": ""},
        "name": names,
        "position": pos,
        "velocity": vel,
        "effort": [],
    }


def raw_mcap(records: list[Any], *, footer: bool = True) -> bytes:
    """An MCAP file of exactly these records (mcap.records objects), for files no writer makes:
    decompression bombs, lying chunk headers."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import DataEnd, Footer

    b = RecordBuilder()
    for r in records:
        r.write(b)
    if footer:
        DataEnd(0).write(b)
        Footer(0, 0, 0).write(b)
    magic = b"\x89MCAP0\r\n"
    return magic + b.end() + (magic if footer else b"")


def message_records(channel_id: int, msgs: list[tuple[int, bytes]]) -> bytes:
    """The bytes of Message records, as they sit inside a chunk."""
    import struct

    out = bytearray()
    for t, data in msgs:
        out += struct.pack("<BQHIQQ", 5, 22 + len(data), channel_id, 0, t, t) + data
    return bytes(out)
