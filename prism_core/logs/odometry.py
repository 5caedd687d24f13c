"""Decoders of odometry (``prism.Odometry`` JSON, ``nav_msgs/msg/Odometry`` CDR) and phase-marker
channels (``prism.Phase`` JSON, ``std_msgs/msg/String`` CDR). Same paths as ``joints``."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from prism_core.logs import cdr_fast
from prism_core.logs.container import MessageRefs, RawChannel
from prism_core.logs.decode import (
    NUMBER,
    ChannelDecoder,
    Columns,
    OdomStream,
    PhaseStream,
    Timing,
    check_finite,
    field_of,
    floats,
    json_stamp,
    ros_stamp,
    timing_cols,
    vector,
)
from prism_core.logs.errors import LogFormatError
from prism_core.logs.grid import Grid
from prism_core.logs.resample import rotate_inverse

_PARTS = (
    (slice(0, 3), "position", "xyz"),
    (slice(3, 7), "orientation", "wxyz"),
    (slice(7, 10), "linear velocity", "xyz"),
    (slice(10, 13), "angular velocity", "xyz"),
)


class OdomDecoder(ChannelDecoder):
    def __init__(self, ch: RawChannel, encoding: str, grid: Grid | None = None) -> None:
        super().__init__(ch, encoding, grid)
        self.cols = Columns()
        self.frame_id = self.child = ""
        self._layout: cdr_fast.Layout | None = None
        self._layout_tried = False
        # only for the standard definition (``msgdef``): it gives the fast readers' order ``()``
        self._fast = cdr_fast.odometry if self.fast_order == () else None

    def _take(self, buf: bytes, refs: MessageRefs) -> None:
        n = len(refs.starts)
        if self.encoding == "ros2":
            self._checked(buf, refs, self._bulk(buf, refs))
        elif self.lazy:
            matched, stamps, rest = self._match(buf, refs)
            other = self._checked(buf, refs, rest)
            stamp_of = dict(zip(matched, stamps, strict=True)) | other
            need = self._needed([stamp_of[k] for k in range(n)], refs.log_times)
            is_matched = set(matched)
            read = [k for k in range(n) if need[k] and k in is_matched]
            skip = [k for k in range(n) if not need[k] and k in is_matched]
            self._checked(buf, refs, self._common(buf, refs, read))
            self._skip(skip, [stamp_of[k] for k in skip], refs)
        elif self.count == 0:  # the first message alone on the checked path: frame ids, the template
            first = self._checked(buf, refs, [0])
            self._checked(buf, refs, self._common(buf, refs, range(1, n)))
            self._learn(buf, refs, first[0])
        else:
            self._checked(buf, refs, self._common(buf, refs, range(n)))

    def _common(self, buf: bytes, refs: MessageRefs, todo: range | list[int]) -> list[int]:
        """Well-typed JSON odometry without a call per field; the indexes of the others."""
        loads, number = json.loads, NUMBER
        got: list[list[Any]] = []
        world: list[bool] = []
        stamps: list[int | None] = []
        ok: list[int] = []
        rest: list[int] = []
        for k in todo:
            try:
                m = loads(buf[refs.starts[k] : refs.ends[k]])
                p, q, lin, ang = m["position"], m["orientation"], m["linear"], m["angular"]
                v = [p["x"], p["y"], p["z"], q["w"], q["x"], q["y"], q["z"]]
                v += [lin["x"], lin["y"], lin["z"], ang["x"], ang["y"], ang["z"]]
                tf, stamp = m.get("twist_frame", "body"), m.get("stamp_ns")
            except (ValueError, TypeError, KeyError, AttributeError):
                rest.append(k)
                continue
            if (
                set(map(type, v)) <= number
                and tf in ("body", "world")
                and (stamp is None or (type(stamp) is int and stamp >= 0))
            ):
                got.append(v)
                world.append(tf == "world")
                stamps.append(stamp)
                ok.append(k)
            else:
                rest.append(k)
        if ok:
            vals = floats(got, 13, lambda i: f"{self.ch.topic}: message {refs.index[ok[i]]}")
            cols = timing_cols(stamps, [refs.log_times[k] for k in ok], [refs.index[k] for k in ok])
            self._add(vals, np.asarray(world, dtype=bool), cols)
        return rest

    def _checked(self, buf: bytes, refs: MessageRefs, todo: list[int]) -> dict[int, int | None]:
        """Each message on its own, every field checked; the stamp by index."""
        if not todo:
            return {}
        vals = np.zeros((len(todo), 13))
        world = np.zeros(len(todo), dtype=bool)
        stamps: list[int | None] = []
        fast = self._fast
        for row, k in enumerate(todo):
            i = refs.index[k]
            data = buf[refs.starts[k] : refs.ends[k]]
            msg = fast(data) if fast is not None else None
            if msg is None:
                msg = self._decode(data, i)
            stamp, vals[row], world[row], fid, cid = self._fields(msg, i)
            stamps.append(stamp)
            if self.count == 0 and k == 0:  # the channel's first message
                self.frame_id, self.child = fid, cid
        self._add(
            vals, world, timing_cols(stamps, [refs.log_times[k] for k in todo], [refs.index[k] for k in todo])
        )
        return dict(zip(todo, stamps, strict=True))

    def _fields(self, m: Any, i: int) -> tuple[int | None, list[float], bool, str, str]:
        where = f"{self.ch.topic}: message {i}"
        if self.encoding == "json":
            v = (
                vector(m.get("position"), "xyz", f"{where}.position")
                + vector(m.get("orientation"), "wxyz", f"{where}.orientation")
                + vector(m.get("linear"), "xyz", f"{where}.linear")
                + vector(m.get("angular"), "xyz", f"{where}.angular")
            )
            tf = m.get("twist_frame", "body")
            if tf not in ("body", "world"):
                raise LogFormatError(f"{where}.twist_frame must be 'body' or 'world', got {tf!r}")
            fid, cid = m.get("frame_id", ""), m.get("child_frame_id", "")
            stamp = json_stamp(m.get("stamp_ns"), where)
            world = tf == "world"
        else:
            pose = field_of(field_of(m, "pose"), "pose")
            twist = field_of(field_of(m, "twist"), "twist")
            v = (
                vector(field_of(pose, "position"), "xyz", f"{where}.pose.position")
                + vector(field_of(pose, "orientation"), "wxyz", f"{where}.pose.orientation")
                + vector(field_of(twist, "linear"), "xyz", f"{where}.twist.linear")
                + vector(field_of(twist, "angular"), "xyz", f"{where}.twist.angular")
            )
            fid, cid = field_of(field_of(m, "header"), "frame_id"), field_of(m, "child_frame_id")
            stamp, world = ros_stamp(m), False
        return stamp, v, world, (fid if isinstance(fid, str) else ""), (cid if isinstance(cid, str) else "")

    def _add(
        self, vals: np.ndarray, world: np.ndarray, cols: dict[str, np.ndarray], keep: np.ndarray | None = None
    ) -> None:
        """Checks every row; keeps those in ``keep`` (all by default)."""
        topic, index = self.ch.topic, cols["index"]
        for sl, what, names in _PARTS:
            check_finite(vals[:, sl], topic, what, list(names), index)
        quat = vals[:, 3:7]
        norms = np.linalg.norm(quat, axis=1)
        if norms.min() < 1e-9:
            i = int(index[int(np.argmin(norms))])
            raise LogFormatError(f"{topic}: message {i} has a zero-length orientation quaternion")
        quat = quat / norms[:, None]
        lin, ang = vals[:, 7:10].copy(), vals[:, 10:13].copy()
        if world.any():
            lin[world] = rotate_inverse(quat[world], lin[world])
            ang[world] = rotate_inverse(quat[world], ang[world])
        pos = vals[:, 0:3].copy()
        if keep is not None:
            pos, quat, lin, ang = pos[keep], quat[keep], lin[keep], ang[keep]
            cols = {k: v[keep] for k, v in cols.items()}
        self.cols.add(pos=pos, quat=quat, lin=lin, ang=ang, **cols)

    def _bulk(self, buf: bytes, refs: MessageRefs) -> list[int]:
        starts, ends = refs.starts, refs.ends
        if self._fast is None:  # not the standard definition: no layout of it is known
            return list(range(len(starts)))
        if not self._layout_tried:
            self._layout_tried = True
            self._layout = self._trusted_layout(buf[starts[0] : ends[0]])
        lay = self._layout
        if lay is None:
            return list(range(len(starts)))
        ok: list[int] = []
        rest: list[int] = []
        for k in range(len(starts)):
            (ok if lay.matches(buf, starts[k], ends[k]) else rest).append(k)
        if ok:
            at = np.asarray(starts, dtype=np.int64)[ok]
            pose = cdr_fast.values(buf, at, (lay.floats["pose"][0], 7))
            twist = cdr_fast.values(buf, at, (lay.floats["twist"][0], 6))
            vals = np.concatenate([pose[:, 0:3], pose[:, [6, 3, 4, 5]], twist], axis=1)  # w x y z
            stamps = cdr_fast.stamps(buf, at)
            log_times = [refs.log_times[k] for k in ok]
            cols = timing_cols(stamps, log_times, [refs.index[k] for k in ok])
            keep = self._needed(stamps, log_times) if self.grid is not None else None
            self._add(vals, np.zeros(len(ok), dtype=bool), cols, keep)
            if keep is not None:
                skip = [ok[i] for i in np.flatnonzero(~keep)]
                self._skip(skip, stamps[~keep].tolist(), refs)
        return rest

    def _trusted_layout(self, data: bytes) -> cdr_fast.Layout | None:
        lay = cdr_fast.odometry_layout(data)
        fast = cdr_fast.odometry(data)
        if lay is None or fast is None:
            return None
        try:
            generic = self._generic(data)
        except Exception:  # the generic decoder fails on it: the per-message pass reports that
            return None
        if not cdr_fast.same_message(fast, generic):
            return None
        self.frame_id = fast["header"]["frame_id"]
        self.child = fast["child_frame_id"]
        return lay

    def result(self) -> OdomStream:
        c = self.cols
        times = c.timing()
        all_times = times
        if self.skipped.parts:
            s = self.skipped.timing()
            all_times = Timing(
                np.concatenate([times.stamp, s.stamp]),
                np.concatenate([times.has_stamp, s.has_stamp]),
                np.concatenate([times.log_time, s.log_time]),
                np.concatenate([times.index, s.index]),
            )
        return OdomStream(
            self.ch.topic,
            times,
            all_times,
            c.get("pos", 3),
            c.get("quat", 4),
            c.get("lin", 3),
            c.get("ang", 3),
            self.frame_id or "world",
            self.child or "base",
        )


class PhaseDecoder(ChannelDecoder):
    def __init__(self, ch: RawChannel, encoding: str, grid: Grid | None = None) -> None:
        super().__init__(ch, encoding, None)  # a few markers: always read in full
        self.cols = Columns()
        self.names: list[str] = []

    def _take(self, buf: bytes, refs: MessageRefs) -> None:
        stamps: list[int | None] = []
        for k, (s, e) in enumerate(zip(refs.starts, refs.ends, strict=True)):
            i = refs.index[k]
            m = self._decode(buf[s:e], i)
            name = m.get("phase") if self.encoding == "json" else field_of(m, "data")
            if not isinstance(name, str) or not name:
                raise LogFormatError(f"{self.ch.topic}: message {i} must carry a non-empty phase name")
            self.names.append(name)
            where = f"{self.ch.topic}: message {i}"
            stamps.append(json_stamp(m.get("stamp_ns"), where) if self.encoding == "json" else None)
        self.cols.add(**timing_cols(stamps, refs.log_times, refs.index))

    def result(self) -> PhaseStream:
        return PhaseStream(self.ch.topic, self.cols.timing(), self.names)
