"""Turns raw MCAP channels into typed streams (joint states, odometry, phases), both encodings.

Every message is checked: a field of the wrong type, a length mismatch, a NaN or an infinity, time
that does not increase, all become a LogFormatError naming the topic, the message index and the
field. Nothing is resampled here (see ``resample``); times stay integer nanoseconds.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from prism_core.logs import cdr_fast
from prism_core.logs import schema as S
from prism_core.logs.container import RawChannel
from prism_core.logs.errors import LogFormatError
from prism_core.logs.model import ChannelInfo

KINDS = ("joints", "odom", "phase")
_JSON_KIND = {S.JOINT_STATE: "joints", S.ODOMETRY: "odom", S.PHASE: "phase"}
_ROS_KIND = {S.ROS_JOINT_STATE: "joints", S.ROS_ODOMETRY: "odom", S.ROS_STRING: "phase"}
_DEFAULT_TOPIC = {"joints": S.TOPIC_JOINTS, "odom": S.TOPIC_ODOM, "phase": S.TOPIC_PHASE}


@dataclass
class JointGroup:
    """Messages of one channel that all carry the same joint names (one publisher)."""

    topic: str
    names: tuple[str, ...]
    t_ns: np.ndarray  # (N,) int64
    pos: np.ndarray  # (N, k)
    vel: np.ndarray | None  # (N, k), None when the messages carry no velocities
    first_index: list[int] = field(default_factory=list)  # message index in the channel, per row


@dataclass
class OdomStream:
    topic: str
    t_ns: np.ndarray
    pos: np.ndarray  # (N, 3)
    quat: np.ndarray  # (N, 4) w, x, y, z, unit
    linvel: np.ndarray  # (N, 3) body frame
    angvel: np.ndarray  # (N, 3) body frame
    frame_id: str
    child_frame_id: str


@dataclass
class Streams:
    joints: list[JointGroup]
    odom: OdomStream | None
    phases: list[tuple[int, str]]
    used: list[ChannelInfo]
    found: list[ChannelInfo]
    encodings: set[str]
    notes: list[str]


def channel_info(ch: RawChannel) -> ChannelInfo:
    return ChannelInfo(ch.topic, ch.schema_name, ch.message_encoding, len(ch.data))


def classify(ch: RawChannel) -> tuple[str, str] | None:
    """(kind, encoding) of a channel PRISM can read, else None."""
    if ch.schema is None:
        # schemaless JSON is valid MCAP: accepted on the standard topics only
        kind = {v: k for k, v in _DEFAULT_TOPIC.items()}.get(ch.topic)
        return (kind, "json") if kind is not None and ch.message_encoding == "json" else None
    if ch.message_encoding == "json" and ch.schema_name in _JSON_KIND:
        return _JSON_KIND[ch.schema_name], "json"
    if ch.message_encoding == "cdr" and ch.schema.encoding == "ros2msg" and ch.schema_name in _ROS_KIND:
        return _ROS_KIND[ch.schema_name], "ros2"
    return None


def usable_hint() -> str:
    return (
        f"readable channels are JSON '{S.JOINT_STATE}' / '{S.ODOMETRY}' / '{S.PHASE}' or ROS 2 CDR "
        f"'{S.ROS_JOINT_STATE}' / '{S.ROS_ODOMETRY}' / '{S.ROS_STRING}'"
    )


def pick_channels(channels: list[RawChannel]) -> tuple[dict[str, tuple[RawChannel, str]], list[str]]:
    """The channel used for each kind: the default topic if present, else the one with most messages."""
    by_kind: dict[str, list[tuple[RawChannel, str]]] = {k: [] for k in KINDS}
    for ch in channels:
        c = classify(ch)
        if c is not None and ch.data:
            by_kind[c[0]].append((ch, c[1]))
    chosen: dict[str, tuple[RawChannel, str]] = {}
    notes: list[str] = []
    for kind, cands in by_kind.items():
        if not cands:
            continue
        cands.sort(key=lambda ce: (ce[0].topic != _DEFAULT_TOPIC[kind], -len(ce[0].data), ce[0].topic))
        chosen[kind] = cands[0]
        if len(cands) > 1:
            notes.append(
                f"{kind}: used {cands[0][0].topic}, ignored " + ", ".join(c.topic for c, _ in cands[1:])
            )
    return chosen, notes


# ---------------------------------------------------------------- per-message decoding


def _json_decoder(ch: RawChannel) -> Callable[[bytes], Any]:
    def decode(data: bytes) -> Any:
        obj = json.loads(data)
        if not isinstance(obj, dict):
            raise ValueError(f"expected a JSON object, got {type(obj).__name__}")
        return obj

    return decode


def _ros_decoder(ch: RawChannel) -> Callable[[bytes], Any]:
    from mcap_ros2.decoder import DecoderFactory

    try:
        dec = DecoderFactory().decoder_for("cdr", ch.schema)
    except Exception as exc:  # the msgdef parser on an arbitrary schema text
        raise LogFormatError(
            f"channel {ch.topic}: ROS 2 schema '{ch.schema_name}' cannot be parsed: "
            f"{type(exc).__name__}: {exc}"
        ) from None
    if dec is None:
        raise LogFormatError(f"channel {ch.topic}: no CDR decoder for schema '{ch.schema_name}'")
    return dec


def _with_fast_path(ch: RawChannel, generic: Callable[[bytes], Any]) -> Callable[[bytes], Any]:
    """The fast CDR reader of this schema if it agrees with the generic decoder on sample messages."""
    fast = cdr_fast.FAST.get(ch.schema_name)
    if fast is None or not ch.data:
        return generic
    n = len(ch.data)
    for i in sorted({0, n // 2, n - 1}):
        got = fast(ch.data[i])
        try:
            ok = got is not None and cdr_fast.same_message(got, generic(ch.data[i]))
        except Exception:  # the generic decoder fails on this sample: let the full pass report it
            ok = False
        if not ok:
            return generic

    def decode(data: bytes) -> Any:
        msg = fast(data)
        return msg if msg is not None else generic(data)

    return decode


def _decode_all(ch: RawChannel, encoding: str) -> list[Any]:
    decode = _json_decoder(ch) if encoding == "json" else _with_fast_path(ch, _ros_decoder(ch))
    out = []
    for i, data in enumerate(ch.data):
        try:
            out.append(decode(data))
        except Exception as exc:  # json / CDR decoding of untrusted bytes
            raise LogFormatError(
                f"{ch.topic}: message {i} cannot be decoded as {ch.schema_name} ({encoding}): "
                f"{type(exc).__name__}: {exc}"
            ) from None
    return out


def _get(obj: Any, key: str) -> Any:
    return obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise LogFormatError(f"{where} must be a number, got {type(v).__name__}")
    try:
        return float(v)
    except OverflowError:
        raise LogFormatError(f"{where} is an infinite value ({v})") from None


def _numbers(v: Any, where: str) -> list[float]:
    if type(v) is list and all(type(x) is float for x in v):
        return v  # the common case, checked without a call per element
    if isinstance(v, bytes | bytearray | str) or not isinstance(v, list | tuple):
        raise LogFormatError(f"{where} must be a list of numbers, got {type(v).__name__}")
    return [_number(x, f"{where}[{j}]") for j, x in enumerate(v)]


def _vector(obj: Any, keys: str, where: str) -> list[float]:
    if obj is None:
        raise LogFormatError(f"{where} is missing")
    return [_number(_get(obj, k), f"{where}.{k}") for k in keys]


def _stamp_ns(msg: Any, encoding: str, where: str) -> int | None:
    """The message's own measurement time, None when it has none (then log_time is used)."""
    if encoding == "json":
        v = msg.get("stamp_ns")
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise LogFormatError(f"{where}.stamp_ns must be a non-negative integer, got {v!r}")
        return v
    header = _get(msg, "header")
    stamp = _get(header, "stamp") if header is not None else None
    if stamp is None:
        return None
    sec, nsec = _get(stamp, "sec"), _get(stamp, "nanosec")
    if not isinstance(sec, int) or not isinstance(nsec, int):
        return None
    t = sec * 1_000_000_000 + nsec
    return t if t > 0 else None


def _times(ch: RawChannel, msgs: list[Any], encoding: str) -> np.ndarray:
    stamps = [_stamp_ns(m, encoding, f"{ch.topic}: message {i}") for i, m in enumerate(msgs)]
    # one clock per channel: message stamps when every message has one, else the recording times
    t = stamps if all(s is not None for s in stamps) else ch.log_times
    return np.asarray(t, dtype=np.int64)


def check_increasing(t_ns: np.ndarray, topic: str, rows: list[int] | None = None) -> None:
    if t_ns.size > 1:
        bad = np.flatnonzero(np.diff(t_ns) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            idx = rows[k] if rows is not None else k
            raise LogFormatError(
                f"non-monotonic time on {topic}: message {idx} is stamped {int(t_ns[k])} ns, "
                f"not after the previous one ({int(t_ns[k - 1])} ns)"
            )


def _check_finite(arr: np.ndarray, topic: str, what: str, cols: list[str], rows: list[int]) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad)[0])
        raise LogFormatError(
            f"NaN or infinite value on {topic}: {what} of '{cols[c]}' in message {rows[r]} ({arr[r, c]})"
        )


# ---------------------------------------------------------------- streams


def joint_groups(ch: RawChannel, encoding: str) -> list[JointGroup]:
    msgs = _decode_all(ch, encoding)
    t_all = _times(ch, msgs, encoding)
    groups: dict[tuple[str, ...], dict[str, list[Any]]] = {}
    for i, m in enumerate(msgs):
        where = f"{ch.topic}: message {i}"
        names = _get(m, "name")
        if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
            raise LogFormatError(f"{where}: 'name' must be a list of joint names")
        if len(set(names)) != len(names):
            raise LogFormatError(f"{where}: joint names repeat in 'name'")
        pos = _numbers(_get(m, "position"), f"{where}.position")
        vel_raw = _get(m, "velocity")
        vel = [] if vel_raw is None else _numbers(vel_raw, f"{where}.velocity")
        if len(pos) != len(names):
            raise LogFormatError(f"{where}: {len(names)} joint names but {len(pos)} positions")
        if vel and len(vel) != len(names):
            raise LogFormatError(f"{where}: {len(names)} joint names but {len(vel)} velocities")
        g = groups.setdefault(tuple(names), {"t": [], "pos": [], "vel": [], "rows": []})
        g["t"].append(int(t_all[i]))
        g["pos"].append(pos)
        g["vel"].append(vel or None)
        g["rows"].append(i)
    out: list[JointGroup] = []
    seen: dict[str, tuple[str, ...]] = {}
    for names, g in groups.items():
        for n in names:
            if n in seen:
                raise LogFormatError(
                    f"{ch.topic}: joint '{n}' is published in messages with different name lists "
                    f"({len(seen[n])} and {len(names)} names); one list per joint is supported"
                )
            seen[n] = names
        t = np.asarray(g["t"], dtype=np.int64)
        check_increasing(t, ch.topic, g["rows"])
        pos = np.asarray(g["pos"], dtype=np.float64).reshape(len(t), len(names))
        _check_finite(pos, ch.topic, "position", list(names), g["rows"])
        vel = None
        if all(v is not None for v in g["vel"]):
            vel = np.asarray(g["vel"], dtype=np.float64).reshape(len(t), len(names))
            _check_finite(vel, ch.topic, "velocity", list(names), g["rows"])
        out.append(JointGroup(ch.topic, names, t, pos, vel, g["rows"]))
    return out


def odom_stream(ch: RawChannel, encoding: str) -> OdomStream:
    msgs = _decode_all(ch, encoding)
    t = _times(ch, msgs, encoding)
    check_increasing(t, ch.topic)
    n = len(msgs)
    pos, quat, lin, ang = np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 3)), np.zeros((n, 3))
    world_twist = np.zeros(n, dtype=bool)
    frame_id = child = ""
    for i, m in enumerate(msgs):
        where = f"{ch.topic}: message {i}"
        if encoding == "json":
            pos[i] = _vector(m.get("position"), "xyz", f"{where}.position")
            quat[i] = _vector(m.get("orientation"), "wxyz", f"{where}.orientation")
            lin[i] = _vector(m.get("linear"), "xyz", f"{where}.linear")
            ang[i] = _vector(m.get("angular"), "xyz", f"{where}.angular")
            tf = m.get("twist_frame", "body")
            if tf not in ("body", "world"):
                raise LogFormatError(f"{where}.twist_frame must be 'body' or 'world', got {tf!r}")
            world_twist[i] = tf == "world"
            fid, cid = m.get("frame_id", ""), m.get("child_frame_id", "")
        else:
            pose = _get(_get(m, "pose"), "pose")
            twist = _get(_get(m, "twist"), "twist")
            pos[i] = _vector(_get(pose, "position"), "xyz", f"{where}.pose.position")
            quat[i] = _vector(_get(pose, "orientation"), "wxyz", f"{where}.pose.orientation")
            lin[i] = _vector(_get(twist, "linear"), "xyz", f"{where}.twist.linear")
            ang[i] = _vector(_get(twist, "angular"), "xyz", f"{where}.twist.angular")
            fid, cid = _get(_get(m, "header"), "frame_id"), _get(m, "child_frame_id")
        if i == 0:
            frame_id, child = (fid if isinstance(fid, str) else ""), (cid if isinstance(cid, str) else "")
    rows = list(range(n))
    for arr, what, cols in (
        (pos, "position", ["x", "y", "z"]),
        (quat, "orientation", ["w", "x", "y", "z"]),
        (lin, "linear velocity", ["x", "y", "z"]),
        (ang, "angular velocity", ["x", "y", "z"]),
    ):
        _check_finite(arr, ch.topic, what, cols, rows)
    norms = np.linalg.norm(quat, axis=1)
    if n and norms.min() < 1e-9:
        i = int(np.argmin(norms))
        raise LogFormatError(f"{ch.topic}: message {i} has a zero-length orientation quaternion")
    quat /= norms[:, None]
    if world_twist.any():
        from prism_core.logs.resample import rotate_inverse

        lin[world_twist] = rotate_inverse(quat[world_twist], lin[world_twist])
        ang[world_twist] = rotate_inverse(quat[world_twist], ang[world_twist])
    return OdomStream(ch.topic, t, pos, quat, lin, ang, frame_id or "world", child or "base")


def phase_markers(ch: RawChannel, encoding: str) -> list[tuple[int, str]]:
    msgs = _decode_all(ch, encoding)
    t = _times(ch, msgs, encoding)
    check_increasing(t, ch.topic)
    out = []
    for i, m in enumerate(msgs):
        name = m.get("phase") if encoding == "json" else _get(m, "data")
        if not isinstance(name, str) or not name:
            raise LogFormatError(f"{ch.topic}: message {i} must carry a non-empty phase name")
        out.append((int(t[i]), name))
    return out


def streams(channels: list[RawChannel]) -> Streams:
    found = [channel_info(c) for c in channels]
    chosen, notes = pick_channels(channels)
    used = [channel_info(ch) for ch, _ in chosen.values()]
    encodings = {enc for _, enc in chosen.values()}
    joints = joint_groups(*chosen["joints"]) if "joints" in chosen else []
    odom = odom_stream(*chosen["odom"]) if "odom" in chosen else None
    phases = phase_markers(*chosen["phase"]) if "phase" in chosen else []
    return Streams(joints, odom, phases, used, found, encodings, notes)
