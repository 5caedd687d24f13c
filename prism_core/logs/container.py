"""Reads the records of an MCAP file defensively: every failure becomes a LogFormatError.

The ``mcap`` library parses the container; this module only bounds what it may do with untrusted
bytes (no read or decompression larger than the file / the declared chunk size, checksums on) and
translates its failures into a message that says *where* and *what*: not MCAP, truncated, corrupt.
"""

from __future__ import annotations

import dataclasses
import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from prism_core.logs.errors import LogFormatError

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 512 * 2**20  # an uncompressed chunk larger than this is refused, not allocated
_PIECE = 2**20


@dataclass
class RawChannel:
    """One channel and its messages, in file order."""

    id: int
    topic: str
    message_encoding: str
    schema: Schema | None
    log_times: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)

    @property
    def schema_name(self) -> str:
        return self.schema.name if self.schema is not None else ""


@dataclass
class McapContents:
    profile: str
    channels: list[RawChannel]


class _BoundedReader:
    """A read-only view that never asks the OS for more than what is left, and notes short reads."""

    def __init__(self, fh: IO[bytes], size: int) -> None:
        self._fh = fh
        self.size = size
        self.pos = 0
        self.short_read = False

    def read(self, n: int = -1) -> bytes:
        left = self.size - self.pos
        want = left if n is None or n < 0 else min(n, left)
        data = self._fh.read(want)
        self.pos += len(data)
        if n is not None and n >= 0 and len(data) < n:
            self.short_read = True
        return data

    def readable(self) -> bool:
        return True


def _open(source: str | os.PathLike[str] | bytes | bytearray | memoryview) -> tuple[IO[bytes], int, str]:
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        return io.BytesIO(data), len(data), "<bytes>"
    path = Path(source)
    if not path.is_file():
        raise LogFormatError(f"log file not found: {path}")
    try:
        return path.open("rb"), path.stat().st_size, str(path)
    except OSError as exc:
        raise LogFormatError(f"cannot read log file {path}: {exc.strerror or exc}") from None


def read_contents(source: str | os.PathLike[str] | bytes | bytearray | memoryview) -> McapContents:
    """All channels and messages of an MCAP file; raises LogFormatError for anything unreadable."""
    fh, size, name = _open(source)
    try:
        return _read(fh, size, name)
    finally:
        fh.close()


def _read(fh: IO[bytes], size: int, name: str) -> McapContents:
    head = fh.read(len(MAGIC))
    fh.seek(0)
    if size == 0:
        raise LogFormatError(f"{name} is empty, not an MCAP file")
    if head != MAGIC[: len(head)] or (len(head) < len(MAGIC) and size >= len(MAGIC)):
        raise LogFormatError(f"{name} is not an MCAP file (it starts with {head[:8]!r}, not the MCAP magic)")
    if size < len(MAGIC):
        raise LogFormatError(f"{name} is truncated: {size} bytes, shorter than the MCAP magic")

    stream = _BoundedReader(fh, size)
    state = _Collector()
    try:
        # no record size limit: _BoundedReader already never reads past the end, and an over-long
        # record then shows as a short read, i.e. truncation
        reader = StreamReader(stream, emit_chunks=True, validate_crcs=True, record_size_limit=None)  # type: ignore[arg-type]
        for record in reader.records:
            if stream.short_read:
                break  # the record just read was cut off by the end of the file
            state.add(record)
    except LogFormatError:
        raise
    except Exception as exc:  # the mcap library on untrusted bytes: any failure is a bad file
        if stream.short_read or stream.pos >= size:
            raise LogFormatError(_truncated(name, size, state)) from None
        raise LogFormatError(
            f"{name} is corrupt MCAP near byte {stream.pos} of {size}: {type(exc).__name__}: {exc}"
        ) from None
    if stream.short_read or not state.footer_seen:
        raise LogFormatError(_truncated(name, size, state))
    return McapContents(profile=state.profile, channels=list(state.channels.values()))


def _truncated(name: str, size: int, state: _Collector) -> str:
    return (
        f"{name} is truncated: it ends after {size} bytes without the MCAP footer "
        f"({state.messages} messages were readable before the cut)"
    )


class _Collector:
    def __init__(self) -> None:
        self.profile = ""
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, RawChannel] = {}
        self.messages = 0
        self.footer_seen = False
        self.header_seen = False

    def add(self, record: object) -> None:
        if isinstance(record, Header):
            self.header_seen = True
            self.profile = record.profile
        elif not self.header_seen:
            raise LogFormatError(
                f"MCAP file does not begin with a Header record (found {type(record).__name__})"
            )
        elif isinstance(record, Chunk):
            for inner in _chunk_records(record):
                self.add(inner)
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self._add_channel(record)
        elif isinstance(record, Message):
            ch = self.channels.get(record.channel_id)
            if ch is None:
                raise LogFormatError(
                    f"corrupt MCAP: a message refers to undeclared channel id {record.channel_id}"
                )
            ch.log_times.append(record.log_time)
            ch.data.append(record.data)
            self.messages += 1
        elif isinstance(record, Footer):
            self.footer_seen = True

    def _add_channel(self, ch: Channel) -> None:
        if ch.id in self.channels:
            return  # channels are repeated in the summary section
        schema = None
        if ch.schema_id != 0:
            schema = self.schemas.get(ch.schema_id)
            if schema is None:
                raise LogFormatError(
                    f"corrupt MCAP: channel '{ch.topic}' refers to undeclared schema id {ch.schema_id}"
                )
        self.channels[ch.id] = RawChannel(ch.id, ch.topic, ch.message_encoding, schema)


def _chunk_records(chunk: Chunk) -> list[object]:
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise LogFormatError(
            f"MCAP chunk declares {chunk.uncompressed_size} uncompressed bytes, over the "
            f"{MAX_CHUNK_BYTES}-byte limit (corrupt file?)"
        )
    raw = _decompress(chunk)
    if len(raw) != chunk.uncompressed_size:
        raise LogFormatError(
            f"corrupt MCAP chunk: {len(raw)} bytes after decompression, header says {chunk.uncompressed_size}"
        )
    plain = dataclasses.replace(chunk, compression="", data=raw)
    try:
        return list(breakup_chunk(plain, validate_crc=True))
    except (struct.error, ValueError, IndexError) as exc:
        raise LogFormatError(f"corrupt MCAP chunk: {type(exc).__name__}: {exc}") from None


def _decompress(chunk: Chunk) -> bytes:
    limit = chunk.uncompressed_size
    if chunk.compression == "":
        return bytes(chunk.data)
    try:
        if chunk.compression == "zstd":
            import zstandard

            out = io.BytesIO()
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as rd:
                while out.tell() <= limit:
                    piece = rd.read(_PIECE)
                    if not piece:
                        break
                    out.write(piece)
            return out.getvalue()
        if chunk.compression == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
    except Exception as exc:  # decompressors on corrupt input raise their own error types
        raise LogFormatError(f"corrupt MCAP chunk: {chunk.compression} decompression failed: {exc}") from None
    raise LogFormatError(f"MCAP chunk uses unsupported compression '{chunk.compression}'")
