"""Fast CDR decoding of the two ROS 2 messages robot logs are made of.

``mcap_ros2`` decodes any schema but reads arrays one element at a time (~0.5 ms per
JointState of 29 joints); a 10-minute 500 Hz log would take minutes. These readers know the
standard layouts of ``sensor_msgs/msg/JointState`` and ``nav_msgs/msg/Odometry`` (little-endian
CDR, alignment relative to the payload after the 4-byte encapsulation header) and return the
same structure as the generic decoder, as plain dicts. They return None on anything unexpected.
A channel uses them only if its own message definition is proven to read alike (``msgdef``:
the standard one, or JointState's fields in another order, which they take), and the batch
reader only after its first message decoded alike by the generic decoder too.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_CDR_LE = 1


class _Short(Exception):
    pass


class _Cursor:
    __slots__ = ("buf", "off")

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.off = 4

    def align(self, n: int) -> None:
        rel = self.off - 4
        self.off += (-rel) % n

    def u32(self) -> int:
        self.align(4)
        if self.off + 4 > len(self.buf):
            raise _Short
        v: int
        (v,) = _U32.unpack_from(self.buf, self.off)
        self.off += 4
        return v

    def i32(self) -> int:
        self.align(4)
        if self.off + 4 > len(self.buf):
            raise _Short
        v: int
        (v,) = _I32.unpack_from(self.buf, self.off)
        self.off += 4
        return v

    def string(self) -> str:
        n = self.u32()
        if self.off + n > len(self.buf):
            raise _Short
        raw = self.buf[self.off : self.off + max(n - 1, 0)]
        self.off += n
        return raw.decode("utf-8")

    def f64(self, n: int) -> list[float]:
        if n == 0:
            return []
        self.align(8)
        if self.off + 8 * n > len(self.buf):
            raise _Short
        out: list[float] = np.frombuffer(self.buf, dtype="<f8", count=n, offset=self.off).tolist()
        self.off += 8 * n
        return out

    def f64_seq(self) -> list[float]:
        n = self.u32()
        if n > (len(self.buf) - self.off) // 8:
            raise _Short
        return self.f64(n)

    def done(self) -> bool:
        return len(self.buf) - self.off < 8  # at most trailing padding left


def _header(c: _Cursor) -> dict[str, Any]:
    sec = c.i32()
    nanosec = c.u32()
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": c.string()}


# the last name block seen and its decoding: a publisher sends the same names in every message
_NAMES_CACHE: tuple[bytes, list[str]] = (b"", [])


def _names(c: _Cursor) -> list[str]:
    global _NAMES_CACHE
    c.align(4)
    block, names = _NAMES_CACHE  # one tuple read: consistent even if another thread replaces it
    if block and c.buf.startswith(block, c.off):
        c.off += len(block)
        return list(names)
    start = c.off
    n = c.u32()
    if n > len(c.buf):
        raise _Short
    names = [c.string() for _ in range(n)]
    _NAMES_CACHE = (bytes(c.buf[start : c.off]), names)
    return list(names)


#: JointState's fields after its header, in the standard definition's order; a definition may
#: list them in another (``msgdef.check_definition`` gives it), and the readers below take it
JOINT_FIELDS = ("name", "position", "velocity", "effort")


def joint_state(buf: bytes, order: tuple[str, ...] = JOINT_FIELDS) -> dict[str, Any] | None:
    if len(buf) < 4 or buf[1] != _CDR_LE:
        return None
    c = _Cursor(buf)
    try:
        msg: dict[str, Any] = {"header": _header(c)}
        for name in order:
            msg[name] = _names(c) if name == "name" else c.f64_seq()
    except (_Short, UnicodeDecodeError):
        return None
    return msg if c.done() else None


def _xyz(v: list[float]) -> dict[str, float]:
    return {"x": v[0], "y": v[1], "z": v[2]}


def odometry(buf: bytes) -> dict[str, Any] | None:
    if len(buf) < 4 or buf[1] != _CDR_LE:
        return None
    c = _Cursor(buf)
    try:
        header = _header(c)
        child = c.string()
        pose = c.f64(3 + 4 + 36)
        twist = c.f64(3 + 3 + 36)
    except (_Short, UnicodeDecodeError):
        return None
    if not c.done():
        return None
    orientation = {"x": pose[3], "y": pose[4], "z": pose[5], "w": pose[6]}
    return {
        "header": header,
        "child_frame_id": child,
        "pose": {"pose": {"position": _xyz(pose[0:3]), "orientation": orientation}, "covariance": pose[7:]},
        "twist": {
            "twist": {"linear": _xyz(twist[0:3]), "angular": _xyz(twist[3:6])},
            "covariance": twist[6:],
        },
    }


# ---------------------------------------------------------------- whole batches of one layout


@dataclass(frozen=True)
class Layout:
    """Byte offsets of one message layout: what must equal the reference message, and where the
    values are. Messages of one publisher share it (same frame ids, joint names and array sizes),
    so a batch of them is read with a few numpy gathers instead of a parse per message."""

    length: int
    fixed: tuple[tuple[int, int], ...]  # [a, b) byte ranges equal to the reference's
    floats: dict[str, tuple[int, int]]  # name -> (offset, count) of little-endian float64 values
    ref: bytes

    def matches(self, buf: bytes, start: int, end: int) -> bool:
        if end - start != self.length:
            return False
        ref = self.ref
        return all(buf[start + a : start + b] == ref[a:b] for a, b in self.fixed)


def joint_layout(buf: bytes, order: tuple[str, ...] = JOINT_FIELDS) -> Layout | None:
    """The layout of this JointState (little-endian CDR, its fields after the header in
    ``order``), None for anything the batch reader does not handle (the per-message readers
    then do)."""
    if len(buf) < 4 or buf[1] != _CDR_LE:
        return None
    c = _Cursor(buf)
    fixed = [(0, 2)]  # the encapsulation kind; bytes 4..12 are the stamp
    floats: dict[str, tuple[int, int]] = {}
    segment = 12  # frame id, names, then each array's count and padding: all fixed
    n = -1
    try:
        _header(c)
        for name in order:
            if name == "name":
                n = _count_names(c)
                continue
            k = c.u32()
            if k:
                c.align(8)
            if k > (len(buf) - c.off) // 8:
                return None
            fixed.append((segment, c.off))
            floats[name] = (c.off, k)
            c.off += 8 * k
            segment = c.off
    except (_Short, UnicodeDecodeError):
        return None
    if not c.done():
        return None
    if any(k not in (0, n) or (name == "position" and k != n) for name, (_, k) in floats.items()):
        return None  # an array of another length than the names
    if order[-1] == "name":  # the names after the last array: fixed bytes too
        fixed.append((segment, c.off))
    return Layout(len(buf), tuple(fixed), floats, bytes(buf))


def _count_names(c: _Cursor) -> int:
    n = c.u32()
    if n > len(c.buf):
        raise _Short
    for _ in range(n):
        c.string()
    return n


def odometry_layout(buf: bytes) -> Layout | None:
    if len(buf) < 4 or buf[1] != _CDR_LE:
        return None
    c = _Cursor(buf)
    try:
        _header(c)
        c.string()
        c.align(8)
    except (_Short, UnicodeDecodeError):
        return None
    off = c.off
    if len(buf) - (off + 8 * 85) not in range(0, 8):
        return None
    floats = {"pose": (off, 43), "twist": (off + 8 * 43, 42)}
    return Layout(len(buf), ((0, 2), (12, off)), floats, bytes(buf))


def gather(buf: bytes, starts: np.ndarray, offset: int, nbytes: int) -> np.ndarray:
    """(m, nbytes) uint8: bytes [offset, offset + nbytes) of every message starting at ``starts``."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    return arr[starts[:, None] + (offset + np.arange(nbytes))]


def stamps(buf: bytes, starts: np.ndarray) -> np.ndarray:
    """header.stamp of every message, int64 ns (sec is int32, nanosec uint32, from byte 4)."""
    raw = gather(buf, starts, 4, 8)
    sec = raw[:, 0:4].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = raw[:, 4:8].copy().view("<u4")[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


def values(buf: bytes, starts: np.ndarray, field: tuple[int, int]) -> np.ndarray:
    off, k = field
    return gather(buf, starts, off, 8 * k).view("<f8").reshape(len(starts), k)


FAST: dict[str, Callable[[bytes], dict[str, Any] | None]] = {
    "sensor_msgs/msg/JointState": joint_state,
    "nav_msgs/msg/Odometry": odometry,
}


def _get(obj: Any, key: str) -> Any:
    return obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)


def same_message(fast: Any, generic: Any) -> bool:
    """Structural equality of a fast-decoded dict and a generic decoded message (NaN == NaN)."""
    if isinstance(fast, dict):
        return all(same_message(v, _get(generic, k)) for k, v in fast.items())
    if isinstance(fast, list):
        if not isinstance(generic, list | tuple) or len(fast) != len(generic):
            return False
        return all(same_message(a, b) for a, b in zip(fast, generic, strict=True))
    if isinstance(fast, float):
        return isinstance(generic, float) and (fast == generic or (fast != fast and generic != generic))
    equal: bool = fast == generic
    return equal
