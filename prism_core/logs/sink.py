"""The ``container.Sink`` that decodes every readable channel while the file is read, and picks
the stream used for each kind at the end.

A stream is a topic: every channel declared on it is part of it (a recorder re-registers its
channel after a reconnect, publishers with different QoS get a channel each), so their messages
are numbered together in file order and their decoded rows merged. Each channel keeps a decoder
of its own, because each has its own schema (its own message definition).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from prism_core.logs.container import MessageRefs, RawChannel
from prism_core.logs.decode import (
    DEFAULT_TOPIC,
    KINDS,
    ChannelDecoder,
    JointGroup,
    OdomStream,
    PhaseStream,
    Streams,
    Timing,
    channel_info,
    classify,
)
from prism_core.logs.errors import LogFormatError
from prism_core.logs.grid import Grid
from prism_core.logs.joints import JointDecoder
from prism_core.logs.odometry import OdomDecoder, PhaseDecoder

_DECODERS: dict[str, type[ChannelDecoder]] = {
    "joints": JointDecoder,
    "odom": OdomDecoder,
    "phase": PhaseDecoder,
}


@dataclass
class _Topic:
    """One stream: a topic's channels of one kind, and how many of their messages came so far."""

    kind: str
    topic: str
    decoders: list[ChannelDecoder] = field(default_factory=list)
    count: int = 0

    def number(self, parts: list[MessageRefs]) -> None:
        """Each message's index in the stream: file order across the topic's channels (offsets
        into one buffer are in file order)."""
        n = sum(len(r.starts) for r in parts)
        if len(parts) == 1:
            parts[0].index = list(range(self.count, self.count + n))
        else:
            starts = np.concatenate([np.asarray(r.starts, dtype=np.int64) for r in parts])
            rank = np.empty(n, dtype=np.int64)
            rank[np.argsort(starts, kind="stable")] = np.arange(self.count, self.count + n)
            at = 0
            for r in parts:
                r.index = rank[at : at + len(r.starts)].tolist()
                at += len(r.starts)
        self.count += n


@dataclass
class StreamSink:
    """``grid``: the resampling grid when known up front (JSON channels are then read lazily)."""

    grid: Grid | None = None
    topics: dict[tuple[str, str], _Topic] = field(default_factory=dict)
    route: dict[int, tuple[_Topic, ChannelDecoder]] = field(default_factory=dict)

    def wants(self, channel: RawChannel) -> bool:
        c = classify(channel)
        if c is None:
            return False
        kind, encoding = c
        dec = _DECODERS[kind](channel, encoding, self.grid)
        stream = self.topics.setdefault((kind, channel.topic), _Topic(kind, channel.topic))
        stream.decoders.append(dec)
        self.route[channel.id] = (stream, dec)
        return True

    def take(self, buf: bytes, batches: list[tuple[RawChannel, MessageRefs]]) -> None:
        by_topic: dict[int, tuple[_Topic, list[tuple[ChannelDecoder, MessageRefs]]]] = {}
        for ch, refs in batches:
            stream, dec = self.route[ch.id]
            by_topic.setdefault(id(stream), (stream, []))[1].append((dec, refs))
        for stream, parts in by_topic.values():
            stream.number([r for _, r in parts])
            for dec, refs in parts:
                dec.take(buf, refs)

    def streams(self, channels: list[RawChannel]) -> Streams:
        """The stream used for each kind: the default topic if present, else the one with most messages."""
        by_kind: dict[str, list[_Topic]] = {k: [] for k in KINDS}
        for t in self.topics.values():
            if t.count:
                by_kind[t.kind].append(t)
        chosen: dict[str, _Topic] = {}
        notes: list[str] = []
        for kind, cands in by_kind.items():
            if not cands:
                continue
            cands.sort(key=lambda t: (t.topic != DEFAULT_TOPIC[kind], -t.count, t.topic))
            chosen[kind] = cands[0]
            if len(cands) > 1:
                ignored = ", ".join(t.topic for t in cands[1:])
                notes.append(f"{kind}: used {cands[0].topic}, ignored {ignored}")
        for t in chosen.values():
            several = [d for d in t.decoders if d.count]
            if len(several) > 1:
                ids = ", ".join(str(d.ch.id) for d in several)
                notes.append(
                    f"{t.topic} is declared by {len(several)} channels (ids {ids}); their {t.count} "
                    "messages were read as one stream"
                )
        joints = _joints(chosen["joints"]) if "joints" in chosen else []
        incomplete = "joints" in chosen and (
            any(isinstance(d, JointDecoder) and d.incomplete for d in chosen["joints"].decoders)
            or any(g.vel is None and len(g.all_times) != len(g.times) for g in joints)
        )
        used = [d for t in chosen.values() for d in t.decoders if d.count]
        return Streams(
            joints,
            _odom(chosen["odom"]) if "odom" in chosen else None,
            _phase(chosen["phase"]) if "phase" in chosen else None,
            [channel_info(d.ch) for d in used],
            [channel_info(c) for c in channels],
            {d.encoding for d in used},
            notes,
            incomplete=incomplete,
            lazy=any(d.skipped.parts for d in used),
        )


def _timing(parts: list[Timing]) -> Timing:
    if len(parts) == 1:
        return parts[0]
    return Timing(
        np.concatenate([p.stamp for p in parts]),
        np.concatenate([p.has_stamp for p in parts]),
        np.concatenate([p.log_time for p in parts]),
        np.concatenate([p.index for p in parts]),
    )


def _joints(t: _Topic) -> list[JointGroup]:
    """The topic's joint groups, those of one name list merged across its channels (rows in any
    order: the clock orders them by time, ties by index)."""
    by_names: dict[tuple[str, ...], list[JointGroup]] = {}
    for d in t.decoders:
        assert isinstance(d, JointDecoder)
        if d.count:
            for g in d.result():
                by_names.setdefault(g.names, []).append(g)
    seen: dict[str, tuple[str, ...]] = {}
    for names in by_names:
        for n in names:
            other = seen.setdefault(n, names)
            if other != names:
                raise LogFormatError(
                    f"{t.topic}: joint '{n}' is published in messages with different name lists "
                    f"({len(other)} and {len(names)} names); one list per joint is supported"
                )
    out = []
    for names, gs in by_names.items():
        if len(gs) == 1:
            out.append(gs[0])
            continue
        vels = [g.vel for g in gs]
        vel = None if any(v is None for v in vels) else np.concatenate([v for v in vels if v is not None])
        pos = np.concatenate([g.pos for g in gs])
        out.append(
            JointGroup(
                t.topic, names, _timing([g.times for g in gs]), pos, vel, _timing([g.all_times for g in gs])
            )
        )
    return out


def _odom(t: _Topic) -> OdomStream:
    decs = [d for d in t.decoders if d.count and isinstance(d, OdomDecoder)]
    frames = sorted({(d.frame_id, d.child) for d in decs if d.frame_id or d.child})
    if len(frames) > 1:
        listed = "; ".join(f"{f or '?'} -> {c or '?'}" for f, c in frames)
        raise LogFormatError(
            f"{t.topic}: its channels give the base pose in different frames ({listed}); "
            "one frame per topic is supported"
        )
    parts = [d.result() for d in decs]
    if len(parts) == 1:
        return parts[0]
    frame_id, child = frames[0] if frames else ("", "")
    return OdomStream(
        t.topic,
        _timing([p.times for p in parts]),
        _timing([p.all_times for p in parts]),
        np.concatenate([p.pos for p in parts]),
        np.concatenate([p.quat for p in parts]),
        np.concatenate([p.linvel for p in parts]),
        np.concatenate([p.angvel for p in parts]),
        frame_id or "world",  # the defaults OdomDecoder.result gives
        child or "base",
    )


def _phase(t: _Topic) -> PhaseStream:
    parts = [d.result() for d in t.decoders if d.count and isinstance(d, PhaseDecoder)]
    if len(parts) == 1:
        return parts[0]
    return PhaseStream(t.topic, _timing([p.times for p in parts]), [n for p in parts for n in p.names])
