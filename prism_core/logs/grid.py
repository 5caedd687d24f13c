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
    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        self.period = Fraction(10**9) / Fraction(self.rate_hz)  # ns, exact for the float rate
        self._period_f = float(self.period)

    def first_at_or_after(self, t_ns: int) -> float:
        """Seconds from ``t_ns`` to the first grid instant at or after it (in [0, 1 / rate))."""
        k = math.ceil(Fraction(int(t_ns)) / self.period)
        return float(k * self.period - int(t_ns)) * 1e-9

    def _phase(self, t_ns: int) -> float:
        """ns from the grid instant at or before ``t_ns`` to ``t_ns``."""
        k = math.floor(Fraction(int(t_ns)) / self.period)
        return float(int(t_ns) - k * self.period)

    def needed(self, t_ns: np.ndarray) -> np.ndarray:
        """For messages of one batch (any order, times in ns), whether interpolation may read
        each: a grid instant lies between its time-order neighbours in the batch. The batch's
        earliest and latest messages are always needed (their neighbours are elsewhere)."""
        if len(t_ns) <= 2:
            return np.ones(len(t_ns), dtype=bool)
        u, inverse = np.unique(t_ns, return_inverse=True)  # equal times share one decision
        rel = (u - u[0]).astype(np.float64) + self._phase(int(u[0]))
        lo = np.empty_like(rel)
        hi = np.empty_like(rel)
        lo[1:], hi[:-1] = rel[:-1], rel[1:]
        lo[0], hi[-1] = -np.inf, np.inf
        p = self._period_f
        keep = np.floor((hi + _MARGIN_NS) / p) >= np.ceil((lo - _MARGIN_NS) / p)
        keep[0] = keep[-1] = True
        return keep[inverse]
