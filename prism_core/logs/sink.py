"""The ``container.Sink`` that decodes every readable channel while the file is read, and picks
the channel used for each kind of stream at the end."""

from __future__ import annotations

from dataclasses import dataclass, field

from prism_core.logs.container import MessageRefs, RawChannel
from prism_core.logs.decode import DEFAULT_TOPIC, KINDS, ChannelDecoder, Streams, channel_info, classify
from prism_core.logs.grid import Grid
from prism_core.logs.joints import JointDecoder
from prism_core.logs.odometry import OdomDecoder, PhaseDecoder

_DECODERS: dict[str, type[ChannelDecoder]] = {
    "joints": JointDecoder,
    "odom": OdomDecoder,
    "phase": PhaseDecoder,
}


@dataclass
class StreamSink:
    """``grid``: the resampling grid when known up front (JSON channels are then read lazily)."""

    grid: Grid | None = None
    decoders: dict[int, tuple[str, ChannelDecoder]] = field(default_factory=dict)

    def wants(self, channel: RawChannel) -> bool:
        c = classify(channel)
        if c is None:
            return False
        kind, encoding = c
        self.decoders[channel.id] = (kind, _DECODERS[kind](channel, encoding, self.grid))
        return True

    def take(self, channel: RawChannel, buf: bytes, refs: MessageRefs) -> None:
        self.decoders[channel.id][1].take(buf, refs)

    def streams(self, channels: list[RawChannel]) -> Streams:
        """The channel used for each kind: the default topic if present, else the one with most messages."""
        by_kind: dict[str, list[ChannelDecoder]] = {k: [] for k in KINDS}
        for kind, dec in self.decoders.values():
            if dec.count:
                by_kind[kind].append(dec)
        chosen: dict[str, ChannelDecoder] = {}
        notes: list[str] = []
        for kind, cands in by_kind.items():
            if not cands:
                continue
            cands.sort(key=lambda d: (d.ch.topic != DEFAULT_TOPIC[kind], -d.count, d.ch.topic))
            chosen[kind] = cands[0]
            if len(cands) > 1:
                ignored = ", ".join(d.ch.topic for d in cands[1:])
                notes.append(f"{kind}: used {cands[0].ch.topic}, ignored {ignored}")
        joints, odom, phase = chosen.get("joints"), chosen.get("odom"), chosen.get("phase")
        assert joints is None or isinstance(joints, JointDecoder)
        assert odom is None or isinstance(odom, OdomDecoder)
        assert phase is None or isinstance(phase, PhaseDecoder)
        return Streams(
            joints.result() if joints is not None else [],
            odom.result() if odom is not None else None,
            phase.result() if phase is not None else None,
            [channel_info(d.ch) for d in chosen.values()],
            [channel_info(c) for c in channels],
            {d.encoding for d in chosen.values()},
            notes,
            incomplete=joints is not None and joints.incomplete,
            lazy=any(d.skipped.parts for d in chosen.values()),
        )
