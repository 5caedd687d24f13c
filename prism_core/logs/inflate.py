"""Bounded decompression of one MCAP chunk: never more output than its header declares."""

from __future__ import annotations

from collections.abc import Callable

from prism_core.logs.errors import LogFormatError


def decompress(compression: str, data: bytes, size: int, *, partial: bool) -> bytes:
    """At most ``size + 1`` bytes of output (one more shows a lie); ``partial``: keep what inflates."""
    try:
        if compression == "":
            return bytes(data[: size + 1])
        if compression == "zstd":
            import zstandard

            reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
            return _read_upto(reader.read, size + 1, partial)
        if compression == "lz4":
            import lz4.frame

            dec = lz4.frame.LZ4FrameDecompressor()
            decompressed: bytes = dec.decompress(data, max_length=size + 1)
            return decompressed
    except LogFormatError:
        raise
    except Exception as exc:  # decompressors on corrupt input raise their own error types
        if partial:
            return b""
        raise LogFormatError(f"corrupt MCAP chunk: {compression} decompression failed: {exc}") from None
    raise LogFormatError(f"MCAP chunk uses unsupported compression '{compression}'")


def _read_upto(read: Callable[[int], bytes], limit: int, partial: bool) -> bytes:
    parts: list[bytes] = []
    got = 0
    while got < limit:
        try:
            piece = read(limit - got)
        except Exception:
            if partial:
                break
            raise
        if not piece:
            break
        parts.append(piece)
        got += len(piece)
    return b"".join(parts) if len(parts) != 1 else parts[0]
