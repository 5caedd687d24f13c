"""Decoder of joint-state channels (``prism.JointState`` JSON, ``sensor_msgs/msg/JointState`` CDR).

Three paths, fastest first; each message takes the first that applies and all end in the same
checked arrays: a batch of ROS 2 messages of the channel's byte layout (numpy), JSON messages
with the channel's usual names and well-typed fields (one ``json.loads`` each), and the checked
path that decodes a message on its own and names what is wrong with it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from typing import Any, cast

import numpy as np

from prism_core.logs import cdr_fast
from prism_core.logs.container import MessageRefs, RawChannel
from prism_core.logs.decode import (
    NUMBER,
    ChannelDecoder,
    Columns,
    JointGroup,
    Timing,
    check_finite,
    field_of,
    floats,
    json_stamp,
    numbers,
    ros_stamp,
    timing_cols,
)
from prism_core.logs.errors import LogFormatError
from prism_core.logs.grid import Grid

Names = tuple[str, ...]


class _Rows:
    """Per-message values of one joint group within a batch."""

    __slots__ = ("index", "log_time", "pos", "stamp", "vel")

    def __init__(self) -> None:
        self.stamp: list[int | None] = []
        self.log_time: list[int] = []
        self.index: list[int] = []
        self.pos: list[list[float]] = []
        self.vel: list[list[float] | None] = []


class JointDecoder(ChannelDecoder):
    def __init__(self, ch: RawChannel, encoding: str, grid: Grid | None = None) -> None:
        super().__init__(ch, encoding, grid)
        self.groups: dict[Names, Columns] = {}
        self.no_velocity: set[Names] = set()
        self.skipped_names: Names | None = None  # the group whose unread messages ``skipped`` holds
        self._layout: cdr_fast.Layout | None = None
        self._layout_names: Names = ()
        self._layout_tried = False
        self._ref_names: list[str] | None = None
        # only where the channel's definition is proven to read alike (``msgdef``), in its order
        order = self.fast_order
        self._fast: Callable[[bytes], dict[str, Any] | None] | None = (
            None if order is None else partial(cdr_fast.joint_state, order=order)
        )

    # ------------------------------------------------------------------ a batch

    def _take(self, buf: bytes, refs: MessageRefs) -> None:
        if self.encoding == "ros2":
            self._checked(buf, refs, self._bulk(buf, refs))
        elif self.lazy:
            self._lazy(buf, refs)
        else:
            first = self._checked(buf, refs, self._common(buf, refs, range(len(refs.starts))))
            if self.count == 0 and 0 in first and first[0][2]:
                self._learn(buf, refs, first[0][1])  # the first message has velocities: a template

    def _lazy(self, buf: bytes, refs: MessageRefs) -> None:
        assert self._ref_names is not None
        ref = tuple(self._ref_names)
        matched, stamps, rest = self._match(buf, refs)
        other = self._checked(buf, refs, rest)
        # the grid's decision is per stream: the template's group, matched or not
        mine = sorted(matched + [k for k in rest if other[k][0] == ref])
        stamp_of = dict(zip(matched, stamps, strict=True)) | {k: other[k][1] for k in rest}
        need = self._needed([stamp_of[k] for k in mine], [refs.log_times[k] for k in mine])
        is_matched = set(matched)
        read = [k for k, n in zip(mine, need, strict=True) if n and k in is_matched]
        skip = [k for k, n in zip(mine, need, strict=True) if not n and k in is_matched]
        self._checked(buf, refs, self._common(buf, refs, read))
        self._skip_group(ref, skip, [stamp_of[k] for k in skip], refs)

    def _common(self, buf: bytes, refs: MessageRefs, todo: range | list[int]) -> list[int]:
        """JSON messages with the channel's usual names and well-typed fields, without a call per
        field; returns the indexes of the others, which the checked path decodes and reports."""
        ref = self._ref_names
        if ref is None:
            return list(todo)
        width = len(ref)
        r = _Rows()
        rest: list[int] = []
        loads, number = json.loads, NUMBER
        starts, ends, idx = refs.starts, refs.ends, refs.index
        for k in todo:
            try:
                m = loads(buf[starts[k] : ends[k]])
            except ValueError:
                rest.append(k)
                continue
            if type(m) is not dict or m.get("name") != ref:
                rest.append(k)
                continue
            pos, vel, stamp = m.get("position"), m.get("velocity"), m.get("stamp_ns")
            if (
                type(pos) is list
                and len(pos) == width
                and set(map(type, pos)) <= number
                and (stamp is None or (type(stamp) is int and stamp >= 0))
                and (
                    vel is None
                    or (type(vel) is list and len(vel) in (0, width) and set(map(type, vel)) <= number)
                )
            ):
                r.stamp.append(stamp)
                r.log_time.append(refs.log_times[k])
                r.index.append(idx[k])
                r.pos.append(pos)
                r.vel.append(vel or None)
            else:
                rest.append(k)
        if r.index:
            self._add_rows(tuple(ref), r)
        return rest

    def _checked(
        self, buf: bytes, refs: MessageRefs, todo: list[int]
    ) -> dict[int, tuple[Names, int | None, bool]]:
        """Each message on its own, every field checked; (names, stamp, has velocities) by index."""
        rows: dict[Names, _Rows] = {}
        out: dict[int, tuple[Names, int | None, bool]] = {}
        fast, idx = self._fast, refs.index
        for k in todo:
            data = buf[refs.starts[k] : refs.ends[k]]
            msg = fast(data) if fast is not None else None
            if msg is None:
                msg = self._decode(data, idx[k])
            names, stamp, pos, vel = self._fields(msg, idx[k])
            r = rows.get(names)
            if r is None:
                r = rows[names] = _Rows()
            r.stamp.append(stamp)
            r.log_time.append(refs.log_times[k])
            r.index.append(idx[k])
            r.pos.append(pos)
            r.vel.append(vel)
            out[k] = (names, stamp, vel is not None)
        for names, r in rows.items():
            self._add_rows(names, r)
        return out

    def _fields(self, m: Any, i: int) -> tuple[Names, int | None, list[float], list[float] | None]:
        where = f"{self.ch.topic}: message {i}"
        names = field_of(m, "name")
        if names != self._ref_names:
            if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
                raise LogFormatError(f"{where}: 'name' must be a list of joint names")
            if len(set(names)) != len(names):
                raise LogFormatError(f"{where}: joint names repeat in 'name'")
            if self._ref_names is None:
                self._ref_names = list(names)
        pos = numbers(field_of(m, "position"), f"{where}.position")
        vel_raw = field_of(m, "velocity")
        vel = None if vel_raw is None else numbers(vel_raw, f"{where}.velocity")
        if len(pos) != len(names):
            raise LogFormatError(f"{where}: {len(names)} joint names but {len(pos)} positions")
        if vel and len(vel) != len(names):
            raise LogFormatError(f"{where}: {len(names)} joint names but {len(vel)} velocities")
        stamp = json_stamp(m.get("stamp_ns"), where) if self.encoding == "json" else ros_stamp(m)
        return tuple(names), stamp, pos, (vel or None)

    def _add_rows(self, names: Names, r: _Rows) -> None:
        n = len(names)
        topic = self.ch.topic
        pos = floats(r.pos, n, lambda i: f"{topic}: message {r.index[i]}.position")
        cols = timing_cols(r.stamp, r.log_time, r.index)
        check_finite(pos, topic, "position", list(names), cols["index"])
        if all(v is not None for v in r.vel):
            logged = cast(list[list[float]], r.vel)  # every message has them (checked above)
            vel = floats(logged, n, lambda i: f"{topic}: message {r.index[i]}.velocity")
            check_finite(vel, topic, "velocity", list(names), cols["index"])
        else:
            self._without_velocity(names)
            vel = np.zeros((len(r.pos), n))
        self._group(names).add(pos=pos, vel=vel, **cols)

    def _without_velocity(self, names: Names) -> None:
        self.no_velocity.add(names)

    @property
    def incomplete(self) -> bool:
        """Messages were left unread in a group without velocities, whose finite differences
        need every message: the reader reads the file again, in full."""
        return self.skipped_names in self.no_velocity and bool(self.skipped.parts)

    def _skip_group(self, names: Names, ks: list[int], stamps: list[int | None], refs: MessageRefs) -> None:
        if ks:
            self.skipped_names = names  # one group per channel is read lazily: the template's or layout's
            self._skip(ks, stamps, refs)

    def _group(self, names: Names) -> Columns:
        g = self.groups.get(names)
        if g is None:
            for n in names:
                for other in self.groups:
                    if n in other:
                        raise LogFormatError(
                            f"{self.ch.topic}: joint '{n}' is published in messages with different name "
                            f"lists ({len(other)} and {len(names)} names); one list per joint is supported"
                        )
            g = self.groups[names] = Columns()
        return g

    # ------------------------------------------------------------------ ROS 2: a layout at once

    def _bulk(self, buf: bytes, refs: MessageRefs) -> list[int]:
        """Reads the messages of the channel's layout with numpy; returns the indexes left over."""
        starts, ends = refs.starts, refs.ends
        if self._fast is None:  # not the standard definition: no layout of it is known
            return list(range(len(starts)))
        if not self._layout_tried:
            self._layout_tried = True
            self._layout = self._trusted_layout(buf[starts[0] : ends[0]])
        lay = self._layout
        if lay is None:
            return list(range(len(starts)))
        match = lay.matches
        ok: list[int] = []
        rest: list[int] = []
        for k in range(len(starts)):
            (ok if match(buf, starts[k], ends[k]) else rest).append(k)
        if ok:
            at = np.asarray(starts, dtype=np.int64)[ok]
            names = self._layout_names
            stamps = cdr_fast.stamps(buf, at)
            log_times = [refs.log_times[k] for k in ok]
            cols = timing_cols(stamps, log_times, [refs.index[k] for k in ok])
            pos = cdr_fast.values(buf, at, lay.floats["position"])
            check_finite(pos, self.ch.topic, "position", list(names), cols["index"])
            if lay.floats["velocity"][1]:
                vel = cdr_fast.values(buf, at, lay.floats["velocity"])
                check_finite(vel, self.ch.topic, "velocity", list(names), cols["index"])
                if self.grid is not None:  # every value was checked; keep those the grid reads
                    keep = self._needed(stamps, log_times)
                    skip = [ok[i] for i in np.flatnonzero(~keep)]
                    self._skip_group(names, skip, stamps[~keep].tolist(), refs)
                    pos, vel = pos[keep], vel[keep]
                    cols = {k: v[keep] for k, v in cols.items()}
            else:
                self._without_velocity(names)
                vel = np.zeros_like(pos)
            self._group(names).add(pos=pos, vel=vel, **cols)
        return rest

    def _trusted_layout(self, data: bytes) -> cdr_fast.Layout | None:
        """The layout of the channel's first message, if the generic decoder reads it alike."""
        assert self.fast_order is not None  # _bulk reads no layout without it
        lay = cdr_fast.joint_layout(data, self.fast_order)
        fast = cdr_fast.joint_state(data, self.fast_order)
        if lay is None or fast is None:
            return None
        try:
            generic = self._generic(data)
        except Exception:  # the generic decoder fails on it: the per-message pass reports that
            return None
        if not cdr_fast.same_message(fast, generic) or len(set(fast["name"])) != len(fast["name"]):
            return None
        self._layout_names = tuple(fast["name"])
        return lay

    # ------------------------------------------------------------------ the stream

    def result(self) -> list[JointGroup]:
        out = []
        for names, g in self.groups.items():
            vel = None if names in self.no_velocity else g.get("vel", len(names))
            times = g.timing()
            all_times = times
            if names == self.skipped_names and self.skipped.parts:
                all_times = _joined(times, self.skipped.timing())
            out.append(JointGroup(self.ch.topic, names, times, g.get("pos", len(names)), vel, all_times))
        return out


def _joined(a: Timing, b: Timing) -> Timing:
    return Timing(
        np.concatenate([a.stamp, b.stamp]),
        np.concatenate([a.has_stamp, b.has_stamp]),
        np.concatenate([a.log_time, b.log_time]),
        np.concatenate([a.index, b.index]),
    )
