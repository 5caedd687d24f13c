"""The resampling grid, and which messages it reads.

The grid is the instants ``k / rate`` of the log's clock (k an integer) inside the interval where
every stream has data. Being fixed to the clock rather than to the first message, it is known
before the whole file is read, so a decoder can tell from a message's time alone, and its
neighbours' in the same chunk, whether interpolation will ever read the message: only the two
messages around each grid instant are read (a fifth of a 500 Hz stream resampled at 50 Hz).
Messages arriving later can only move neighbours closer, never make a skipped message needed.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

_MARGIN_NS = 1000.0  # keep messages within 1 us of a window's edge: float rounding never matters


class Grid:
    """The instants ``k / rate`` (ns) of a log's clock. With a whole number of nanoseconds per
    period (50, 100, 500 Hz, ...) everything is integer arithmetic: a grid instant and a message
    at the same nanosecond are the same float in seconds, and interpolation reads exactly the
    messages ``needed`` says. Otherwise a microsecond of slack keeps the neighbours in."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        self.period = Fraction(10**9) / Fraction(self.rate_hz)  # ns, exact for the float rate
        self.period_ns = int(self.period) if self.period.denominator == 1 else None
        self._period_f = float(self.period)

    def start(self, t_ns: int) -> Fraction:
        """The first grid instant at or after ``t_ns`` (ns, exact)."""
        return math.ceil(Fraction(int(t_ns)) / self.period) * self.period

    def times(self, start: Fraction, t_end_ns: int) -> np.ndarray:
        """Seconds since ``start`` of the grid instants from ``start`` up to ``t_end_ns``."""
        if t_end_ns < start:
            return np.zeros(1)
        n = int((Fraction(int(t_end_ns)) - start) / self.period) + 1
        if self.period_ns is not None:
            return (np.arange(n, dtype=np.int64) * self.period_ns) * 1e-9
        return np.arange(n, dtype=np.float64) / self.rate_hz

    def seconds(self, t_ns: np.ndarray, start: Fraction) -> np.ndarray:
        """Message times (ns) as seconds since ``start``, computed as the grid's are."""
        if self.period_ns is not None:  # start is a whole nanosecond then
            return (np.asarray(t_ns, dtype=np.int64) - int(start)) * 1e-9
        base = int(start)
        return (np.asarray(t_ns, dtype=np.int64) - base) * 1e-9 - float(start - base) * 1e-9

    def _phase(self, t_ns: int) -> float:
        """ns from the grid instant at or before ``t_ns`` to ``t_ns``."""
        k = math.floor(Fraction(int(t_ns)) / self.period)
        return float(int(t_ns) - k * self.period)

    def needed(self, t_ns: np.ndarray) -> np.ndarray:
        """For messages of one batch (any order, times in ns), whether interpolation may read
        each: a grid instant lies in [previous, next) of its time-order neighbours in the batch.
        The batch's earliest and latest messages are always needed (their neighbours are
        elsewhere)."""
        if len(t_ns) <= 2:
            return np.ones(len(t_ns), dtype=bool)
        u, inverse = np.unique(np.asarray(t_ns, dtype=np.int64), return_inverse=True)
        keep = np.ones(len(u), dtype=bool)  # equal times share one decision
        if self.period_ns is not None:
            p = self.period_ns
            lo, hi = u[:-2], u[2:]
            first = -((-lo) // p) * p  # the first grid instant at or after the previous message
            keep[1:-1] = first < hi
        else:
            rel = (u - u[0]).astype(np.float64) + self._phase(int(u[0]))
            period = self._period_f
            lo, hi = rel[:-2], rel[2:]
            keep[1:-1] = np.floor((hi + _MARGIN_NS) / period) >= np.ceil((lo - _MARGIN_NS) / period)
        return keep[inverse]
