"""A certified decision threshold: false-safe rate ≤ ε with confidence 1 − δ (beyond the paper).

Let F(α) = P(V̂(x) ≥ α | x unsafe) be the monitor's true false-safe rate. From n labeled unsafe
calibration states (exchangeable with the deployment's unsafe states) with scores sorted
s_(1) ≥ s_(2) ≥ ... ≥ s_(n):

    k* = max { k : P(Binomial(n, ε) ≤ k) ≤ δ },    α̂ = the smallest float above s_(k*+1).

Then P(F(α̂) > ε) ≤ δ: F(α̂) > ε means fewer than k* + 1 calibration scores reach the level t_ε
with F(t_ε) = ε, an event of probability P(Bin(n, ε) ≤ k*) ≤ δ. This is split conformal on the
unsafe class, equivalently an exact (Clopper-Pearson) binomial bound: k* is the largest count of
allowed false-safes whose one-sided 1 − δ upper bound stays ≤ ε. α̂ is the least conservative
threshold with that guarantee, so it keeps as much Safe accuracy as the certificate allows.
It needs n ≥ ln δ / ln(1 − ε) unsafe states (k* = 0); fewer cannot certify anything.

Caveat: the states of one trajectory are strongly correlated, so exchangeability holds between
trajectories, not between states. With few calibration trajectories the effective sample is far
smaller than n and the certificate is optimistic (measured on g1_conveyor: 6 calibration
trajectories, ε = 0.05 certified, 6.0% false-safe on 6 other trajectories). Calibrate on many
trajectories with a stride wider than the correlation length.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from prism_core.errors import InputError
from prism_core.metrics import wilson


def binom_cdf(k: int, n: int, p: float) -> float:
    """P(Binomial(n, p) ≤ k), summed in log space (exact enough for n up to ~1e6)."""
    if k < 0:
        return 0.0
    if k >= n:
        return 1.0
    if p <= 0:
        return 1.0
    if p >= 1:
        return 0.0
    lp, lq = math.log(p), math.log1p(-p)
    terms = [
        math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * lp + (n - i) * lq
        for i in range(k + 1)
    ]
    m = max(terms)
    return min(1.0, math.exp(m) * sum(math.exp(t - m) for t in terms))


def clopper_pearson_upper(k: int, n: int, delta: float) -> float:
    """One-sided 1 − δ upper confidence bound of a proportion after k successes in n trials."""
    if k >= n:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(60):  # bisection: the CDF decreases in p
        mid = (lo + hi) / 2
        if binom_cdf(k, n, mid) > delta:
            lo = mid
        else:
            hi = mid
    return hi


def min_unsafe_for(epsilon: float, delta: float) -> int:
    return math.ceil(math.log(delta) / math.log1p(-epsilon))


@dataclass(frozen=True)
class Calibration:
    alpha: float
    epsilon: float
    delta: float
    n_unsafe: int
    n_safe: int
    allowed_false_safe: int  # k*
    false_safe_on_calibration: int
    false_safe_bound: float  # Clopper-Pearson 1-δ upper bound at the count actually observed
    safe_acc: float
    safe_acc_ci: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["safe_acc_ci"] = list(self.safe_acc_ci)
        return d


def calibrate(v_hat: np.ndarray, y: np.ndarray, epsilon: float, delta: float) -> Calibration:
    """Choose α from calibration scores V̂ and labels y (True = safe); see the module docstring."""
    if not 0 < epsilon < 1:
        raise InputError(f"epsilon must be in (0, 1), got {epsilon}")
    if not 0 < delta < 1:
        raise InputError(f"delta must be in (0, 1), got {delta}")
    v = np.asarray(v_hat, dtype=np.float64)
    y = np.asarray(y, dtype=bool)
    if v.shape != y.shape or v.ndim != 1:
        raise InputError(f"scores and labels must be equal-length 1-D arrays, got {v.shape} and {y.shape}")
    unsafe = np.sort(v[~y])[::-1]
    n = unsafe.size
    need = min_unsafe_for(epsilon, delta)
    if n < need:
        raise InputError(
            f"calibration set has {n} unsafe states; certifying a false-safe rate <= {epsilon} with "
            f"confidence {1 - delta} needs at least {need}"
        )
    k = 0
    while k + 1 < n and binom_cdf(k + 1, n, epsilon) <= delta:
        k += 1
    alpha = float(np.nextafter(unsafe[k], np.inf))
    observed = int((unsafe >= alpha).sum())
    safe = v[y]
    n_ok = int((safe >= alpha).sum())
    return Calibration(
        alpha=alpha,
        epsilon=float(epsilon),
        delta=float(delta),
        n_unsafe=int(n),
        n_safe=int(safe.size),
        allowed_false_safe=int(k),
        false_safe_on_calibration=observed,
        false_safe_bound=clopper_pearson_upper(observed, n, delta),
        safe_acc=n_ok / safe.size if safe.size else math.nan,
        safe_acc_ci=wilson(n_ok, int(safe.size)),
    )
