"""A corpus of robot logs as independent recorders write them, valid and broken.

Written with the ``mcap`` and ``mcap_ros2`` writers (not PRISM's own), the way a robot team's
recorder would: rosbag2-style ROS 2 CDR, chunked or not, zstd / lz4 / no compression, with or
without summary, indexes, statistics and CRCs, messages out of order, channels of other types
(TF, IMU, images, diagnostics, protobuf), attachments and metadata, schemaless JSON, files cut
short. Every valid file must be accepted; every broken one refused with a message naming the
problem. The robot is ``block_brake``'s (one joint, ``x``); ``g1_files`` writes a few for the G1.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer as Ros2Writer

from prism_core.logs import schema as S

T0 = 1_700_000_000 * 10**9
RATE = 100.0  # Hz of the joint states, as a robot's driver publishes them
N = 300  # 3 s

IMU = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
    "================================================================================\n"
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    "================================================================================\n"
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    "================================================================================\n"
    "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    "================================================================================\n"
    "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)
IMAGE = (
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
    "uint32 step\nuint8[] data\n"
    "================================================================================\n"
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    "================================================================================\n"
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)


@dataclass(frozen=True)
class Case:
    name: str
    data: bytes
    expect: str | None = None  # None: accepted; else a part of the rejection message
    note: str | None = None  # accepted with a note containing this
    exact: bool = False  # read at RATE, the joint is ``_x(i)`` at every message i: no message lost


def _stamp(t: int) -> dict[str, Any]:
    return {"sec": t // 10**9, "nanosec": t % 10**9}


def _x(i: int) -> float:
    return 0.2 * math.sin(i / 50)


def _joint_state(t: int, i: int, stamp: int | None = None) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t if stamp is None else stamp), "frame_id": ""},
        "name": ["x"],
        "position": [_x(i)],
        "velocity": [0.2 / 50 * math.cos(i / 50) * RATE],
        "effort": [0.0],
    }


def _times(n: int = N, rate: float = RATE) -> list[int]:
    return [T0 + round(i * 1e9 / rate) for i in range(n)]


class _Ros:
    """ROS 2 CDR through mcap's Writer with any options, encoded by mcap_ros2 (what rosbag2 does)."""

    def __init__(self, **writer_kw: Any) -> None:
        self.buf = io.BytesIO()
        self.w = Writer(self.buf, **writer_kw)
        self.w.start(profile="ros2", library="rosbag2.mcap (corpus)")
        self.schemas: dict[str, tuple[int, Callable[[Any], bytes]]] = {}
        self.channels: dict[str, int] = {}

    def _schema(self, typ: str, msgdef: str) -> int:
        if typ not in self.schemas:
            sid = self.w.register_schema(typ, "ros2msg", msgdef.encode())
            self.schemas[typ] = (sid, serialize_dynamic(typ, msgdef)[typ])
        return self.schemas[typ][0]

    def write(self, topic: str, typ: str, msgdef: str, t: int, msg: dict[str, Any]) -> None:
        sid = self._schema(typ, msgdef)
        if topic not in self.channels:
            meta = {"offered_qos_profiles": "- history: 3\n  depth: 0\n"}
            self.channels[topic] = self.w.register_channel(topic, "cdr", sid, meta)
        self.w.add_message(self.channels[topic], log_time=t, publish_time=t, data=self.schemas[typ][1](msg))

    def joints(self, times: list[int], stamps: list[int] | None = None) -> _Ros:
        for i, t in enumerate(times):
            msg = _joint_state(t, i, None if stamps is None else stamps[i])
            self.write("/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, msg)
        return self

    def done(self) -> bytes:
        self.w.finish()
        return self.buf.getvalue()


def _ros(**kw: Any) -> bytes:
    return _Ros(**kw).joints(_times()).done()


def _with_other_channels(joints: bool = True) -> bytes:
    r = _Ros(chunk_size=64 * 1024)
    r.w.add_metadata("rosbag2", {"serialized_bag_info": "{}", "ros_distro": "humble"})
    rng = np.random.default_rng(0)
    for i, t in enumerate(_times()):
        if joints:
            r.write(
                "/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, _joint_state(t, i)
            )
        r.write(
            "/imu",
            "sensor_msgs/msg/Imu",
            IMU,
            t,
            {
                "header": {"stamp": _stamp(t), "frame_id": "imu"},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [0.0] * 9,
                "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.1},
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81},
                "linear_acceleration_covariance": [0.0] * 9,
            },
        )
        if i % 10 == 0:
            img = {
                "header": {"stamp": _stamp(t), "frame_id": "cam"},
                "height": 48,
                "width": 64,
                "encoding": "mono8",
                "is_bigendian": 0,
                "step": 64,
                "data": rng.integers(0, 255, 48 * 64, dtype=np.uint8).tobytes(),
            }
            r.write("/camera/image_raw", "sensor_msgs/msg/Image", IMAGE, t, img)
            r.write("/rosout_str", S.ROS_STRING, S.ROS_MSGDEFS[S.ROS_STRING], t, {"data": f"tick {i}"})
    pb = r.w.register_schema("foxglove.SceneUpdate", "protobuf", b"\x0a\x03abc")
    ch = r.w.register_channel("/scene", "protobuf", pb)
    r.w.add_message(ch, log_time=T0, publish_time=T0, data=b"\x08\x01")
    r.w.add_attachment(T0, T0, "calibration.yaml", "text/yaml", b"k: 1\n")
    return r.done()


def _out_of_order() -> bytes:
    # two recorder threads: messages reach the file up to 30 ms late
    times = _times()
    rng = np.random.default_rng(1)
    order = np.argsort(np.arange(N) + rng.uniform(0, 3, N))
    r = _Ros()
    for k in order:
        t = times[int(k)]
        r.write(
            "/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, _joint_state(t, int(k))
        )
    return r.done()


def _sim_time_from_zero() -> bytes:
    times = _times()
    return _Ros().joints([t + 7 * 10**9 for t in times], [t - T0 for t in times]).done()


def _headers_left_at_zero() -> bytes:
    times = _times()
    return _Ros().joints(times, [0] * N).done()


def _positions_only() -> bytes:
    r = _Ros()
    for i, t in enumerate(_times()):
        msg = {**_joint_state(t, i), "velocity": [], "effort": []}
        r.write("/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, msg)
    return r.done()


# what another robot's driver package declares: the same fields, velocity listed before position
JOINT_STATE_VELOCITY_FIRST = S.ROS_MSGDEFS[S.ROS_JOINT_STATE].replace(
    "float64[] position\nfloat64[] velocity\n", "float64[] velocity\nfloat64[] position\n"
)


def _redeclared_mid_file() -> bytes:
    """A recorder that re-registers its schema and channel half way (a reconnect, a new writer
    session): /joint_states under a second channel id, the messages split between the two."""
    r = _Ros(chunk_size=4096)
    for i, t in enumerate(_times()):
        if i == N // 2:
            r.channels.clear()
            r.schemas.clear()
        r.write("/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, _joint_state(t, i))
    return r.done()


def _two_publishers_interleaved() -> bytes:
    """Two channels on /joint_states written side by side (one per publisher QoS profile), every
    other message on each: one stream, in file order."""
    r = _Ros()
    sid = r._schema(S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE])
    encode = r.schemas[S.ROS_JOINT_STATE][1]
    cids = [
        r.w.register_channel("/joint_states", "cdr", sid, {"qos": q}) for q in ("reliable", "best_effort")
    ]
    for i, t in enumerate(_times()):
        r.w.add_message(cids[i % 2], log_time=t, publish_time=t, data=encode(_joint_state(t, i)))
    return r.done()


def _velocity_listed_first() -> bytes:
    r = _Ros()
    for i, t in enumerate(_times()):
        r.write("/joint_states", S.ROS_JOINT_STATE, JOINT_STATE_VELOCITY_FIRST, t, _joint_state(t, i))
    return r.done()


def _joint_states_declared_with(definition: bytes) -> bytes:
    """Standard JointState messages under a schema record holding ``definition``."""
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="a broken recorder (corpus)")
    sid = w.register_schema(S.ROS_JOINT_STATE, "ros2msg", definition)
    cid = w.register_channel("/joint_states", "cdr", sid)
    encode = serialize_dynamic(S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE])[S.ROS_JOINT_STATE]
    for i, t in enumerate(_times()):
        w.add_message(cid, log_time=t, publish_time=t, data=encode(_joint_state(t, i)))
    w.finish()
    return buf.getvalue()


def _ros2_writer_default() -> bytes:
    buf = io.BytesIO()
    w = Ros2Writer(buf)
    schema = w.register_msgdef(S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE])
    for i, t in enumerate(_times()):
        w.write_message("/joint_states", schema, _joint_state(t, i), log_time=t, publish_time=t)
    w.finish()
    return buf.getvalue()


def _json(
    schemaless: bool = False,
    compact: bool = False,
    stamps: bool = True,
    other: bool = False,
    **kw: Any,
) -> bytes:
    buf = io.BytesIO()
    w = Writer(buf, **kw)
    w.start(profile="", library="a JSON logger (corpus)")
    sid = (
        0
        if schemaless
        else w.register_schema(S.JOINT_STATE, "jsonschema", S.json_schema_bytes(S.JOINT_STATE))
    )
    cid = w.register_channel("/joint_states", "json", sid)
    if other:
        osid = w.register_schema("diagnostics", "jsonschema", b'{"type": "object"}')
        ocid = w.register_channel("/diagnostics", "json", osid)
    sep = (",", ":") if compact else (", ", ": ")
    for i, t in enumerate(_times()):
        m: dict[str, Any] = {"name": ["x"], "position": [_x(i)], "velocity": [0.4 * math.cos(i / 50)]}
        if stamps:
            m = {"stamp_ns": t, **m}
        w.add_message(cid, log_time=t, publish_time=t, data=json.dumps(m, separators=sep).encode())
        if other and i % 5 == 0:
            w.add_message(ocid, log_time=t, publish_time=t, data=b'{"level": 0, "msg": "ok"}')
    w.finish()
    return buf.getvalue()


def _json_messages(msgs: list[tuple[int, bytes]], encoding: str = "json") -> bytes:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema(S.JOINT_STATE, "jsonschema", S.json_schema_bytes(S.JOINT_STATE))
    cid = w.register_channel("/joint_states", encoding, sid)
    for t, data in msgs:
        w.add_message(cid, log_time=t, publish_time=t, data=data)
    w.finish()
    return buf.getvalue()


def _json_with(
    edit: Callable[[int, dict[str, Any]], dict[str, Any] | bytes], n: int = N, encoding: str = "json"
) -> bytes:
    out = []
    for i, t in enumerate(_times(n)):
        m = edit(i, {"stamp_ns": t, "name": ["x"], "position": [_x(i)], "velocity": [0.0]})
        out.append((t, m if isinstance(m, bytes) else json.dumps(m).encode()))
    return _json_messages(out, encoding)


def _chunk_span(data: bytes) -> tuple[int, int]:
    """(start, end) of the first chunk record's body."""
    import struct

    pos = 8
    while pos < len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            return pos + 9, pos + 9 + length
        pos += 9 + length
    raise ValueError("no chunk")


def _flip_in_chunk(data: bytes) -> bytes:
    a, b = _chunk_span(data)
    out = bytearray(data)
    out[(a + b) // 2] ^= 0x5A
    return bytes(out)


def _cut_in_data(data: bytes) -> bytes:
    """As a crash leaves it: ends inside the data section (half way through its last chunk)."""
    import struct

    pos, last = 8, None
    while pos < len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            last = (pos, pos + 9 + length)
        if op == 0x0F:  # DataEnd: the data section is over
            break
        pos += 9 + length
    assert last is not None
    return data[: (last[0] + last[1]) // 2]


def _bomb() -> bytes:
    import zstandard
    from logs_fixtures import raw_mcap
    from mcap.records import Channel, Chunk, Header, Schema

    c = zstandard.ZstdCompressor().compressobj()
    zeros = b"".join([c.compress(bytes(1 << 20)) for _ in range(256)] + [c.flush()])
    return raw_mcap(
        [
            Header(profile="", library="x"),
            Schema(id=1, name=S.JOINT_STATE, encoding="jsonschema", data=b"{}"),
            Channel(id=1, topic="/joint_states", message_encoding="json", metadata={}, schema_id=1),
            Chunk(
                compression="zstd",
                data=zeros,
                message_start_time=T0,
                message_end_time=T0,
                uncompressed_crc=0,
                uncompressed_size=256 << 20,
            ),
        ]
    )


def _undeclared_channel() -> bytes:
    from logs_fixtures import message_records, raw_mcap
    from mcap.records import Chunk, Header

    body = message_records(7, [(T0, b"{}")])
    chunk = Chunk(
        compression="",
        data=body,
        message_start_time=T0,
        message_end_time=T0,
        uncompressed_crc=0,
        uncompressed_size=len(body),
    )
    return raw_mcap([Header(profile="", library="x"), chunk])


def valid() -> Iterator[Case]:
    yield Case("ros2 rosbag2-style, zstd chunks", _ros())
    yield Case("ros2 via mcap_ros2.Writer", _ros2_writer_default())
    yield Case("ros2 lz4", _ros(compression=CompressionType.LZ4))
    yield Case("ros2 uncompressed chunks", _ros(compression=CompressionType.NONE))
    yield Case("ros2 tiny chunks", _ros(chunk_size=256))
    yield Case("ros2 unchunked", _ros(use_chunking=False))
    yield Case(
        "ros2 no summary, indexes or statistics",
        _ros(
            index_types=IndexType.NONE,
            use_statistics=False,
            use_summary_offsets=False,
            repeat_channels=False,
            repeat_schemas=False,
        ),
    )
    yield Case(
        "ros2 unchunked, no summary",
        _ros(use_chunking=False, index_types=IndexType.NONE, repeat_channels=False),
    )
    yield Case("ros2 without CRCs", _ros(enable_crcs=False))
    yield Case("ros2 with a data-section CRC", _ros(enable_data_crcs=True))
    yield Case("ros2 with TF, IMU, images, protobuf, attachments, metadata", _with_other_channels())
    yield Case("ros2 messages out of order", _out_of_order(), note="out of time order")
    yield Case("ros2 sim time from 0", _sim_time_from_zero())
    yield Case("ros2 headers left at zero", _headers_left_at_zero())
    yield Case("ros2 positions only", _positions_only(), note="finite differences")
    yield Case("ros2 cut short by a crash", _cut_in_data(_ros(chunk_size=4096)), note="truncated")
    yield Case("json with its JSON Schema", _json())
    yield Case("json schemaless on /joint_states", _json(schemaless=True))
    yield Case("json compact separators, lz4", _json(compact=True, compression=CompressionType.LZ4))
    yield Case("json without stamps", _json(stamps=False))
    yield Case("json unchunked with other channels", _json(other=True, use_chunking=False))
    yield Case("json cut short by a power loss", _cut_in_data(_json(chunk_size=8192)), note="truncated")
    yield Case("ros2 /joint_states re-declared mid-file", _redeclared_mid_file(), exact=True)
    yield Case("ros2 two channels on /joint_states, interleaved", _two_publishers_interleaved(), exact=True)
    yield Case("ros2 JointState defined velocity before position", _velocity_listed_first(), exact=True)
    yield Case(
        "json, one message sent twice",
        _json_with(lambda i, m: m if i != 40 else {**m, "stamp_ns": m["stamp_ns"] - 10_000_000}),
        note="repeat an earlier message's time",
    )


def broken() -> Iterator[Case]:
    good = _ros()
    yield Case("empty file", b"", "is empty")
    yield Case("a zip file", b"PK\x03\x04" + bytes(200), "is not an MCAP file")
    yield Case("cut before any message", good[:60], "truncated")
    yield Case("chunk damaged", _flip_in_chunk(good), "corrupt")
    yield Case(
        "chunk damaged, uncompressed", _flip_in_chunk(_ros(compression=CompressionType.NONE)), "corrupt"
    )
    yield Case("no channels", _Ros().done(), "no usable channel")
    yield Case("camera and IMU only", _with_other_channels(joints=False), "no usable channel")
    yield Case(
        "wrong joints", _json_with(lambda i, m: {**m, "name": ["y"]}), "missing joints: the log lacks x"
    )
    yield Case(
        "NaN in one message",
        _json_with(lambda i, m: {**m, "position": [math.nan]} if i == 123 else m),
        "NaN or infinite value on /joint_states: position of 'x' in message 123",
    )
    yield Case(
        "a message that is not JSON",
        _json_with(lambda i, m: b"{not json" if i == 77 else m),
        "message 77 cannot be decoded",
    )
    yield Case(
        "a string where a number goes",
        _json_with(lambda i, m: {**m, "position": ["0.1"]} if i == 9 else m),
        "position[0] must be a number, got str",
    )
    yield Case("0.2 s long", _json_with(lambda i, m: m, n=21), "log too short")
    yield Case(
        "a 3 s hole",
        _json_with(lambda i, m: {**m, "stamp_ns": m["stamp_ns"] + (3 * 10**9 if i > 150 else 0)}),
        "gap after message 150",
    )
    yield Case("a decompression bomb", _bomb(), "decompresses to more than")
    yield Case("message of an undeclared channel", _undeclared_channel(), "undeclared channel id 7")
    yield Case(
        "a JointState schema that is not a message definition",
        _joint_states_declared_with(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe"),
        "is not a ROS 2 message definition",
    )
    yield Case(
        "a JointState schema that is text but no message definition",
        _joint_states_declared_with(b"<html><body>404 Not Found</body></html>\n"),
        "is not a ROS 2 message definition",
    )
    yield Case(
        "a JointState definition without positions",
        _joint_states_declared_with(
            S.ROS_MSGDEFS[S.ROS_JOINT_STATE].replace("float64[] position\n", "").encode()
        ),
        "has no field 'position'",
    )
    yield Case(
        "joint states in protobuf", _json_with(lambda i, m: m, encoding="protobuf"), "no usable channel"
    )


def g1_files(scene: dict[str, Any], log_states: Any, names: list[str]) -> Iterator[tuple[str, bytes]]:
    """A G1 run as a robot team would record it: ROS 2 JointState + Odometry at the driver's rate."""
    st = log_states
    for label, kw in (
        ("ros2 zstd", {}),
        ("ros2 lz4 unchunked", {"compression": CompressionType.LZ4, "use_chunking": False}),
    ):
        r = _Ros(**kw)
        for i in range(len(st)):
            t = T0 + round(float(st.time[i]) * 1e9)
            js = {
                "header": {"stamp": _stamp(t), "frame_id": ""},
                "name": names,
                "position": st.joint_pos[i].tolist(),
                "velocity": st.joint_vel[i].tolist(),
                "effort": [0.0] * len(names),
            }
            r.write("/joint_states", S.ROS_JOINT_STATE, S.ROS_MSGDEFS[S.ROS_JOINT_STATE], t, js)
            q = st.base_quat[i]
            od = {
                "header": {"stamp": _stamp(t), "frame_id": "odom"},
                "child_frame_id": "pelvis",
                "pose": {
                    "pose": {
                        "position": dict(zip("xyz", st.base_pos[i].tolist(), strict=True)),
                        "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]},
                    },
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {
                        "linear": dict(zip("xyz", st.base_linvel[i].tolist(), strict=True)),
                        "angular": dict(zip("xyz", st.base_angvel[i].tolist(), strict=True)),
                    },
                    "covariance": [0.0] * 36,
                },
            }
            r.write("/odom", S.ROS_ODOMETRY, S.ROS_MSGDEFS[S.ROS_ODOMETRY], t, od)
        yield label, r.done()
