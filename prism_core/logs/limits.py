"""Bounds on what reading one untrusted MCAP file may cost, checked while it is read.

A few kilobytes of zstd can expand to gigabytes, or to millions of tiny records; a valid header
can ask for a billion resampled states. Every bound is relative to the file's size (what a real
recorder produces) with a floor for small files, and absolute (what one request may cost).
Measured for reference: PRISM's G1 logs expand 3.3x, a robot standing perfectly still 38x.
"""

from __future__ import annotations

from dataclasses import dataclass

MiB = 2**20


@dataclass(frozen=True)
class ReadLimits:
    expansion: float = 100.0  # decompressed bytes per byte of file
    decompressed_floor: int = 64 * MiB  # small files may always expand this much
    decompressed_max: int = 2048 * MiB  # absolute, whatever the file size
    records_per_byte: float = 0.5  # records (messages, indexes, ...) per byte of file
    records_floor: int = 100_000
    records_max: int = 20_000_000
    declarations_max: int = 16 * MiB  # bytes of schema and channel records kept in memory
    message_max: int = 64 * MiB  # one message

    def decompressed_budget(self, file_size: int) -> int:
        return int(min(self.decompressed_max, max(self.decompressed_floor, self.expansion * file_size)))

    def record_budget(self, file_size: int) -> int:
        return int(min(self.records_max, max(self.records_floor, self.records_per_byte * file_size)))


DEFAULT_LIMITS = ReadLimits()

MAX_RATE_HZ = 1000.0  # resampling rate of a log read without a scenario (a scenario caps at its own)
MAX_TRAJECTORY_BYTES = 256 * MiB  # resampled rows of one log: the sample limit is this / row size
DEFAULT_ROW_BYTES = 8 * 64  # row size assumed without a scenario (a few dozen numbers per state)


def max_samples(row_bytes: int) -> int:
    """Resampled states one log may have, from the bytes each state takes (physics + controller)."""
    return max(2, MAX_TRAJECTORY_BYTES // max(int(row_bytes), 1))
