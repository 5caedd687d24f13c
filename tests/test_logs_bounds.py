"""Bounded parsing: decompression bombs, lying chunk headers and floods of tiny records are refused
while the file is read, in bounded time and memory, with a message naming the limit."""

from __future__ import annotations

import json
import resource
import time
import zlib

import lz4.frame
import pytest
import zstandard
from logs_fixtures import T0_NS, joint_msgs, json_mcap, message_records, raw_mcap
from mcap.records import Channel, Chunk, Header, Schema

from prism_core.logs import LogFormatError, read_mcap
from prism_core.logs import schema as S
from prism_core.logs.limits import MiB, ReadLimits

JOINTS = Schema(id=1, name=S.JOINT_STATE, encoding="jsonschema", data=b"{}")
CHANNEL = Channel(id=1, topic="/joint_states", message_encoding="json", metadata={}, schema_id=1)


def reject(data: bytes, **kw) -> str:
    with pytest.raises(LogFormatError) as info:
        read_mcap(data, **kw)
    return str(info.value)


def _zeros_zstd(n: int) -> bytes:
    """n zero bytes, zstd-compressed in pieces (the test never holds them)."""
    c = zstandard.ZstdCompressor().compressobj()
    piece = bytes(MiB)
    out = [c.compress(piece) for _ in range(n // MiB)]
    return b"".join([*out, c.flush()])


def _chunk(data: bytes, compression: str, size: int, crc: int = 0) -> Chunk:
    return Chunk(
        compression=compression,
        data=data,
        message_start_time=T0_NS,
        message_end_time=T0_NS,
        uncompressed_crc=crc,
        uncompressed_size=size,
    )


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def test_zstd_bomb_is_refused_before_decompressing() -> None:
    # 400 MiB of zeros in about 13 KB: the chunk says so, and that is over the file's budget
    data = raw_mcap(
        [Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(_zeros_zstd(400 * MiB), "zstd", 400 * MiB)]
    )
    assert len(data) < 30_000
    before, t0 = _peak_mb(), time.perf_counter()
    msg = reject(data)
    assert "decompresses to more than" in msg and "decompression bomb" in msg
    assert time.perf_counter() - t0 < 5 and _peak_mb() - before < 50


def test_zstd_frame_larger_than_its_chunk_says_is_cut_at_the_declared_size() -> None:
    # the chunk header declares 1 KiB, the zstd frame itself says 400 MiB: never allocated
    data = raw_mcap(
        [Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(_zeros_zstd(400 * MiB), "zstd", 1024)]
    )
    before = _peak_mb()
    msg = reject(data)
    assert "corrupt MCAP chunk: 1025+ bytes after decompression, its header says 1024" in msg
    assert _peak_mb() - before < 50


def test_lz4_frame_larger_than_its_chunk_says() -> None:
    blob = lz4.frame.compress(bytes(64 * MiB))
    msg = reject(raw_mcap([Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(blob, "lz4", 4096)]))
    assert "4097+ bytes after decompression, its header says 4096" in msg


def test_a_flood_of_tiny_records_is_refused() -> None:
    # about 2 million empty messages (~60 MiB inflated, under the byte budget) in ~200 KB
    one = message_records(1, [(T0_NS, b"")])
    body = one * 2_000_000
    blob = zstandard.ZstdCompressor().compress(body)
    data = raw_mcap(
        [Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(blob, "zstd", len(body), zlib.crc32(body))]
    )
    t0 = time.perf_counter()
    msg = reject(data)
    assert "records for its" in msg and "the limit for a file of this size" in msg
    assert time.perf_counter() - t0 < 30


def test_the_absolute_decompression_limit_holds_for_any_file_size() -> None:
    data = json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=200))})
    tight = ReadLimits(decompressed_floor=1000, decompressed_max=4000)
    assert "decompresses to more than 4000 bytes" in reject(data, limits=tight)
    assert len(read_mcap(data)) > 0  # the default limits admit it


def test_schema_floods_are_refused() -> None:
    schemas = [
        Schema(id=i, name=S.JOINT_STATE, encoding="jsonschema", data=bytes(100_000)) for i in range(1, 200)
    ]
    msg = reject(raw_mcap([Header(profile="", library="t"), *schemas]))
    assert "declares more schema and channel data than PRISM reads" in msg


def test_uncompressed_chunk_whose_size_lies() -> None:
    body = message_records(1, [(T0_NS, json.dumps({"name": ["a"], "position": [1.0]}).encode())])
    msg = reject(
        raw_mcap([Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(body, "", len(body) + 10)])
    )
    assert "bytes after decompression, its header says" in msg


def test_unknown_compression() -> None:
    msg = reject(raw_mcap([Header(profile="", library="t"), JOINTS, CHANNEL, _chunk(b"xx", "brotli", 2)]))
    assert "unsupported compression 'brotli'" in msg
