"""The Wilson score interval of a binomial proportion: one definition for the monitor's metrics and
calibration (learning) and a state's repeated rollouts (engine), which sits below learning."""

from __future__ import annotations

import math
from statistics import NormalDist


def wilson(k: int, n: int, conf: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n; (0, 1) when n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    z = NormalDist().inv_cdf(0.5 + conf / 2)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact ends: rounding would leave 1e-17
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)
