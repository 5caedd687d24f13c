"""Reads the records of an MCAP file in one bounded pass: every failure becomes a LogFormatError.

Records are parsed with the ``mcap`` library's record classes; the walk over them is here rather
than the library's ``StreamReader``, which parses every message-index entry field by field (seconds
on a long log, for records PRISM never uses) and cannot resume a record cut off by the end of the
file. The data section's and each chunk's CRC are checked. Chunks are inflated here too, because
the library's inflate trusts the size a zstd frame declares (a 23 KB chunk can ask for gigabytes):
the declared size must fit the file's remaining budget (``limits.ReadLimits``) and the output is
capped at it while decompressing (``inflate``). Records inside a chunk are walked by offset, and
only the messages of the channels a ``Sink`` wants are handed over, as (start, end) offsets into
the chunk's bytes: nothing per message is kept beyond what the sink decodes.

A file that ends early (a crash, a power loss) is read up to its last readable message, including
the complete records of a partly written last chunk; ``ScanResult.truncation`` says so.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Protocol

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema

from prism_core.logs.errors import LogFormatError
from prism_core.logs.inflate import decompress
from prism_core.logs.limits import DEFAULT_LIMITS, ReadLimits

MAGIC = b"\x89MCAP0\r\n"
_REC = struct.Struct("<BQ")  # opcode, record length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MSG_HEAD = _MSG.size
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_FLUSH_BYTES = 4 * 2**20  # unchunked messages are handed over in batches of about this size
# each record's reader: called with the stream (Message.read also with the record's length)
_PARSED: dict[int, Callable[..., object]] = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.MESSAGE: Message.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.DATA_END: DataEnd.read,
}

Source = str | os.PathLike[str] | bytes | bytearray | memoryview | IO[bytes]  # a file object: seekable


@dataclass
class RawChannel:
    """One channel as declared, and how many messages of it the file holds."""

    id: int
    topic: str
    message_encoding: str
    schema: Schema | None
    messages: int = 0

    @property
    def schema_name(self) -> str:
        return self.schema.name if self.schema is not None else ""


@dataclass
class MessageRefs:
    """Messages of one channel in one buffer, in file order: payload i is buf[starts[i]:ends[i]]
    (offsets into one buffer follow the file's order, also across channels).

    ``index``: each message's place in its stream (the messages of every channel of its topic, in
    file order), set by the sink before decoding; the index messages are named by in errors."""

    starts: list[int] = field(default_factory=list)
    ends: list[int] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)
    index: list[int] = field(default_factory=list)


class Sink(Protocol):
    def wants(self, channel: RawChannel) -> bool:
        """Called once per channel when it is declared: should its messages be handed over?"""
        ...

    def take(self, buf: bytes, batches: list[tuple[RawChannel, MessageRefs]]) -> None:
        """The messages of the wanted channels in one buffer (a chunk, or a batch of unchunked
        messages), every channel's at once: channels of one topic are one stream, in file order."""
        ...


@dataclass(frozen=True)
class Truncation:
    """Where a file without its footer ends, and what could still be read."""

    size: int
    readable_bytes: int  # end of the last complete top-level record
    messages: int  # messages read in all
    salvaged: int  # of which from the partly written chunk at the cut
    data_complete: bool  # the cut is after the data section: every message was read

    def note(self, name: str) -> str:
        if self.data_complete:
            return f"{name} ends after {self.size} bytes without its MCAP footer, after all of its messages"
        part = f", {self.salvaged} of them from the partly written last chunk" if self.salvaged else ""
        return (
            f"{name} is truncated: it ends after {self.size} bytes without the MCAP footer (a crash or "
            f"power loss?); imported up to the last readable message ({self.messages} messages{part})"
        )


@dataclass
class ScanResult:
    profile: str
    channels: list[RawChannel]
    messages: int
    decompressed_bytes: int
    records: int
    truncation: Truncation | None = None


def source_name(source: Source) -> str:
    """How messages name a source: its path, or ``<bytes>`` / the file object's name."""
    if isinstance(source, bytes | bytearray | memoryview):
        return "<bytes>"
    if isinstance(source, str | os.PathLike):
        return str(source)
    return str(getattr(source, "name", "<file>"))


def _open(source: Source) -> tuple[IO[bytes], int, bool]:
    """(file object, size, whether scan closes it)."""
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        return io.BytesIO(data), len(data), True
    if not isinstance(source, str | os.PathLike):
        source.seek(0, io.SEEK_END)
        size = source.tell()
        source.seek(0)
        return source, size, False  # the caller's file: read, not closed
    path = Path(source)
    if not path.is_file():
        raise LogFormatError(f"log file not found: {path}")
    try:
        return path.open("rb"), path.stat().st_size, True
    except OSError as exc:
        raise LogFormatError(f"cannot read log file {path}: {exc.strerror or exc}") from None


def scan(
    source: Source, sink: Sink, limits: ReadLimits = DEFAULT_LIMITS, name: str | None = None
) -> ScanResult:
    """Read every record once, handing the wanted channels' messages to ``sink``; ``name``: how
    messages call the file (default ``source_name``)."""
    fh, size, owned = _open(source)
    try:
        return _Scanner(fh, size, name or source_name(source), sink, limits).run()
    finally:
        if owned:
            fh.close()


class _Scanner:
    def __init__(self, fh: IO[bytes], size: int, name: str, sink: Sink, limits: ReadLimits) -> None:
        self.fh, self.size, self.name, self.sink = fh, size, name, sink
        self.inflate_left = limits.decompressed_budget(size)
        self.inflate_budget = self.inflate_left
        self.records_left = limits.record_budget(size)
        self.records_budget = self.records_left
        self.declared_left = limits.declarations_max
        self.profile = ""
        self.header_seen = self.footer_seen = self.data_end_seen = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, RawChannel] = {}
        self.wanted: dict[int, RawChannel] = {}
        self.messages = 0
        self.salvaged = 0
        self.pending: list[tuple[int, bytes, int]] = []  # unchunked messages of wanted channels
        self.pending_bytes = 0

    # ------------------------------------------------------------------ top level

    def run(self) -> ScanResult:
        self._check_magic()
        good_end = self._records()
        self._flush()
        trunc = None
        if not self.footer_seen:
            if not self.data_end_seen:
                self._salvage(good_end)
            trunc = Truncation(self.size, good_end, self.messages, self.salvaged, self.data_end_seen)
            if self.messages == 0 and not trunc.data_complete:
                raise LogFormatError(
                    f"{self.name} is truncated: it ends after {self.size} bytes without the MCAP footer, "
                    "before any message"
                )
        return ScanResult(
            self.profile,
            list(self.channels.values()),
            self.messages,
            self.inflate_budget - self.inflate_left,
            self.records_budget - self.records_left,
            trunc,
        )

    def _records(self) -> int:
        """Walks the top-level records; returns the end of the last complete one. Records PRISM
        does not use (message and chunk indexes, statistics, attachments) are skipped unparsed,
        but their bytes still count for the data section's CRC."""
        fh, size = self.fh, self.size
        fh.seek(len(MAGIC))
        pos: int = len(MAGIC)
        crc = zlib.crc32(MAGIC)
        while True:
            head = fh.read(9)
            if len(head) < 9:
                return pos
            op, length = _REC.unpack(head)
            if length > size - pos - 9:
                return pos  # the record runs past the end of the file: cut off there
            self._count_records(1)
            if op in _PARSED:
                body = fh.read(length)
                record = self._parse(op, body, pos)
                if op == Opcode.DATA_END:
                    assert isinstance(record, DataEnd)
                    if record.data_section_crc not in (0, crc):
                        raise LogFormatError(
                            f"{self.name} is corrupt: the CRC of its data section does not match"
                        )
                crc = zlib.crc32(body, zlib.crc32(head, crc))
                self._record(record)
            else:
                crc = zlib.crc32(head, crc)
                left = length
                while left:
                    piece = fh.read(min(left, _FLUSH_BYTES))
                    crc = zlib.crc32(piece, crc)
                    left -= len(piece)
            pos += 9 + length
            if op == Opcode.FOOTER:
                if fh.read(len(MAGIC)) != MAGIC:
                    self.footer_seen = False  # no closing magic: as good as cut after the footer
                    self.data_end_seen = True
                return pos

    def _parse(self, op: int, body: bytes, pos: int) -> object:
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if op == Opcode.MESSAGE:
                return Message.read(stream, len(body))
            return _PARSED[op](stream)
        except Exception as exc:  # the mcap library on untrusted bytes: any failure is a bad file
            raise LogFormatError(
                f"{self.name} is corrupt MCAP near byte {pos} of {self.size}: a malformed "
                f"{Opcode(op).name.lower()} record ({type(exc).__name__}: {exc})"
            ) from None

    def _check_magic(self) -> None:
        head = self.fh.read(len(MAGIC))
        self.fh.seek(0)
        if self.size == 0:
            raise LogFormatError(f"{self.name} is empty, not an MCAP file")
        if head != MAGIC[: len(head)] or (len(head) < len(MAGIC) and self.size >= len(MAGIC)):
            raise LogFormatError(
                f"{self.name} is not an MCAP file (it starts with {head[:8]!r}, not the MCAP magic)"
            )
        if self.size < len(MAGIC):
            raise LogFormatError(f"{self.name} is truncated: {self.size} bytes, shorter than the MCAP magic")

    def _record(self, record: object) -> None:
        if isinstance(record, Header):
            if self.header_seen:
                raise LogFormatError("corrupt MCAP: a second Header record")
            self.header_seen = True
            self.profile = record.profile
            return
        if not self.header_seen:
            raise LogFormatError(
                f"MCAP file does not begin with a Header record (found {type(record).__name__})"
            )
        if isinstance(record, Message):
            self._unchunked(record)
            return
        self._flush()  # unchunked messages are handed over before anything that follows them
        if isinstance(record, Chunk):
            self._chunk(record)
        elif isinstance(record, Schema):
            self._schema(record)
        elif isinstance(record, Channel):
            self._channel(record)
        elif isinstance(record, DataEnd):
            self.data_end_seen = True
        elif isinstance(record, Footer):
            self.footer_seen = True

    # ------------------------------------------------------------------ declarations

    def _declare(self, nbytes: int) -> None:
        self.declared_left -= nbytes
        if self.declared_left < 0:
            raise LogFormatError(
                f"{self.name} declares more schema and channel data than PRISM reads "
                f"({DEFAULT_LIMITS.declarations_max} bytes; corrupt file?)"
            )

    def _schema(self, s: Schema) -> None:
        if s.id in self.schemas:
            return  # schemas are repeated in the summary section
        self._declare(len(s.data) + len(s.name) + len(s.encoding))
        self.schemas[s.id] = s

    def _channel(self, ch: Channel) -> None:
        if ch.id in self.channels:
            return  # channels are repeated in the summary section
        self._declare(len(ch.topic) + len(ch.message_encoding) + 16)
        schema = None
        if ch.schema_id != 0:
            schema = self.schemas.get(ch.schema_id)
            if schema is None:
                raise LogFormatError(
                    f"corrupt MCAP: channel '{ch.topic}' refers to undeclared schema id {ch.schema_id}"
                )
        raw = RawChannel(ch.id, ch.topic, ch.message_encoding, schema)
        self.channels[ch.id] = raw
        if self.sink.wants(raw):
            self.wanted[ch.id] = raw

    def _undeclared(self, channel_id: int) -> LogFormatError:
        return LogFormatError(f"corrupt MCAP: a message refers to undeclared channel id {channel_id}")

    # ------------------------------------------------------------------ messages

    def _count_records(self, n: int) -> None:
        self.records_left -= n
        if self.records_left < 0:
            raise LogFormatError(
                f"{self.name} holds more than {self.records_budget} records for its {self.size} bytes "
                "(the limit for a file of this size; corrupt or not a robot log?)"
            )

    def _unchunked(self, m: Message) -> None:
        ch = self.channels.get(m.channel_id)
        if ch is None:
            raise self._undeclared(m.channel_id)
        ch.messages += 1
        self.messages += 1
        if m.channel_id in self.wanted:
            self.pending.append((m.channel_id, m.data, m.log_time))
            self.pending_bytes += len(m.data)
            if self.pending_bytes >= _FLUSH_BYTES:
                self._flush()

    def _flush(self) -> None:
        if not self.pending:
            return
        buf = b"".join(d for _, d, _ in self.pending)
        refs: dict[int, MessageRefs] = {}
        off = 0
        for cid, data, log_time in self.pending:
            r = refs.setdefault(cid, MessageRefs())
            r.starts.append(off)
            off += len(data)
            r.ends.append(off)
            r.log_times.append(log_time)
        self.pending, self.pending_bytes = [], 0
        self.sink.take(buf, [(self.wanted[cid], r) for cid, r in refs.items()])

    def _chunk(self, chunk: Chunk) -> None:
        buf = self._inflate(chunk)
        if chunk.uncompressed_crc != 0 and zlib.crc32(buf) != chunk.uncompressed_crc:
            raise LogFormatError(
                f"corrupt MCAP chunk: CRC of its {len(buf)} bytes does not match (file damaged?)"
            )
        self._walk(buf, partial=False)

    def _take_inflate(self, size: int) -> None:
        if size > self.inflate_left:
            raise LogFormatError(
                f"{self.name} decompresses to more than {self.inflate_budget} bytes, the limit for a file "
                f"of {self.size} bytes (a chunk declares {size} bytes; corrupt or a decompression bomb?)"
            )
        self.inflate_left -= size

    def _inflate(self, chunk: Chunk) -> bytes:
        size = chunk.uncompressed_size
        self._take_inflate(size)
        out = decompress(chunk.compression, chunk.data, size, partial=False)
        if len(out) != size:
            raise LogFormatError(
                f"corrupt MCAP chunk: {len(out)}{'+' if len(out) > size else ''} bytes after "
                f"decompression, its header says {size}"
            )
        return out

    def _walk(self, buf: bytes, *, partial: bool) -> None:
        """Every record of a chunk's bytes; a partial chunk stops at its first incomplete record."""
        n = len(buf)
        off = 0
        records = messages = 0
        found: dict[int, MessageRefs] = {}
        counts: dict[int, int] = {}
        rec, msg = _REC.unpack_from, _MSG.unpack_from
        channels, wanted = self.channels, self.wanted
        allowed = self.records_left
        try:
            while off < n:
                if off + 9 > n:
                    raise _Cut
                op, length = rec(buf, off)
                body = off + 9
                end = body + length
                if end > n:
                    raise _Cut
                records += 1
                if records > allowed:
                    break  # counted below: the record limit stops the walk here
                if op == Opcode.MESSAGE:
                    if length < _MSG_HEAD:
                        raise LogFormatError("corrupt MCAP chunk: a message record is too short")
                    cid, _, log_time, _ = msg(buf, body)
                    messages += 1
                    if cid in wanted:
                        r = found.get(cid)
                        if r is None:
                            r = found[cid] = MessageRefs()
                        r.starts.append(body + _MSG_HEAD)
                        r.ends.append(end)
                        r.log_times.append(log_time)
                    elif cid in channels:
                        counts[cid] = counts.get(cid, 0) + 1
                    else:
                        raise self._undeclared(cid)
                elif op in (Opcode.CHANNEL, Opcode.SCHEMA):
                    self._hand_over(buf, found, counts)  # earlier messages first
                    found, counts = {}, {}
                    stream = ReadDataStream(io.BytesIO(buf[body:end]))
                    try:
                        if op == Opcode.CHANNEL:
                            self._channel(Channel.read(stream))
                        else:
                            self._schema(Schema.read(stream))
                    except LogFormatError:
                        raise
                    except Exception as exc:  # a malformed record inside a checksummed chunk
                        raise LogFormatError(
                            f"corrupt MCAP chunk: {type(exc).__name__} in a channel or schema record"
                        ) from None
                off = end
        except _Cut:
            if not partial:
                raise LogFormatError("corrupt MCAP chunk: a record runs past the end of its chunk") from None
        finally:
            self._count_records(records)
        self.messages += messages
        if partial:
            self.salvaged += messages
        self._hand_over(buf, found, counts)

    def _hand_over(self, buf: bytes, found: dict[int, MessageRefs], counts: dict[int, int]) -> None:
        for cid, k in counts.items():
            self.channels[cid].messages += k
        batches = []
        for cid, refs in found.items():
            ch = self.wanted[cid]
            ch.messages += len(refs.starts)
            batches.append((ch, refs))
        if batches:
            self.sink.take(buf, batches)

    # ------------------------------------------------------------------ a cut file

    def _salvage(self, at: int) -> None:
        """The complete records of a chunk that the cut went through (the last seconds of a run)."""
        self.fh.seek(at)
        tail = self.fh.read(self.size - at)
        if len(tail) < 9 or tail[0] != Opcode.CHUNK:
            return
        head = 9
        if len(tail) < head + _CHUNK_HEAD.size:
            return
        _, _, size, _, clen = _CHUNK_HEAD.unpack_from(tail, head)
        pos = head + _CHUNK_HEAD.size
        if len(tail) < pos + clen + 8:
            return
        try:
            compression = tail[pos : pos + clen].decode()
        except UnicodeDecodeError:
            return
        pos += clen + 8  # the data length, which the cut made wrong
        size = min(size, self.inflate_left)
        try:
            buf = decompress(compression, tail[pos:], size, partial=True)
        except LogFormatError:
            return
        self._take_inflate(len(buf))
        self._walk(buf, partial=True)


class _Cut(Exception):
    """A record of a chunk continues past the bytes at hand."""
