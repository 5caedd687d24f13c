"""A certified decision threshold: false-safe rate ≤ ε with confidence 1 − δ (beyond the paper).

Decision: a state is predicted safe when V̂(x) ≥ α. Two sampling units, two kinds of certificate.

**unit = "state"** (states exchangeable). Let F(α) = P(V̂(x) ≥ α | x unsafe). From n unsafe
calibration states with scores sorted s_(1) ≥ s_(2) ≥ ... ≥ s_(n):

    k* = max { k : P(Binomial(n, ε) ≤ k) ≤ δ },    α̂ = the smallest float above s_(k*+1).

Then P(F(α̂) > ε) ≤ δ: F(α̂) > ε means fewer than k* + 1 calibration scores reach the level t_ε
with F(t_ε) = ε, an event of probability P(Bin(n, ε) ≤ k*) ≤ δ. This is split conformal on the
unsafe class, equivalently an exact (Clopper-Pearson) binomial bound; α̂ is the least conservative
threshold with that guarantee. It needs n ≥ ln δ / ln(1 − ε) unsafe states.
The states of one trajectory are strongly correlated, so this premise is false for states labeled
along trajectories: measured on g1_conveyor (6 calibration trajectories, ε = 0.05 certified, 6.0%
false-safe on 6 other trajectories), and tests/test_calibration.py shows violation rates far above δ
on a synthetic generator with correlated trajectories.

**unit = "trajectory"** (trajectories i.i.d., states within one arbitrarily dependent — true for
nominal seeds drawn independently). Only trajectories with at least one labeled unsafe state count
(n of them); the statement is conditional on a fresh trajectory having unsafe states at the same
labeling stride. Two guarantees:

* ``mean`` (default): R(α) = E[f(α)], f(α) = the fraction of a trajectory's unsafe states with
  V̂ ≥ α: the expected per-trajectory false-safe fraction (the state-level rate with every
  trajectory weighted equally). f ∈ [0, 1] per trajectory; the p-value of "R(α) > ε" given the
  calibration mean r is the Hoeffding-Bentkus one, min(exp(−n·kl(r‖ε)), e·P(Bin(n, ε) ≤ ⌈n r⌉))
  (Bates et al. 2021, "Distribution-free, risk-controlling prediction sets"); α̂ = the smallest
  threshold whose p-value is ≤ δ.
* ``any``: R(α) = P(a fresh trajectory has at least one false-safe state). Per trajectory the score
  is its highest unsafe V̂ (it has a false-safe state iff that is ≥ α); the exact state-level
  binomial rule above is applied to those n per-trajectory scores.

Both are valid for a data-chosen α because R̂ and the p-values are monotone in α: if R(α̂) > ε then
a fixed threshold t' ≥ α̂ with R(t') > ε has R̂(t') ≤ R̂(α̂), so its p-value is ≤ δ too, which has
probability ≤ δ. Both need n ≥ ln δ / ln(1 − ε) trajectories with unsafe states (59 for
ε = δ = 0.05; at R̂ = 0 both p-values are (1 − ε)^n). Fewer trajectories cannot certify anything
and ``calibrate`` refuses with an InputError naming the minimum — a fallback α would be uncertified.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from prism_core.errors import InputError
from prism_core.intervals import wilson

Unit = Literal["state", "trajectory"]
Guarantee = Literal["mean", "any"]

STATEMENTS = {
    ("state", "rate"): "P(an unsafe state is predicted safe) <= {eps} (states treated as exchangeable)",
    ("trajectory", "mean"): "expected per-trajectory false-safe fraction <= {eps} (trajectories i.i.d.)",
    ("trajectory", "any"): "P(a fresh trajectory has a false-safe state) <= {eps} (trajectories i.i.d.)",
}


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
    """Fewest samples (states or trajectories) with which any certificate is possible."""
    return math.ceil(math.log(delta) / math.log1p(-epsilon))


def _kl(r: float, eps: float) -> float:
    """Bernoulli KL divergence kl(r ‖ ε)."""
    out = 0.0
    if r > 0:
        out += r * math.log(r / eps)
    if r < 1:
        out += (1 - r) * math.log((1 - r) / (1 - eps))
    return out


def hb_pvalue(r: float, n: int, eps: float) -> float:
    """Hoeffding-Bentkus p-value of "mean > ε" after a mean r of n i.i.d. [0, 1] variables."""
    if r >= eps:
        return 1.0
    hoeffding = math.exp(-n * _kl(r, eps))
    count = math.ceil(round(n * r, 9))  # round: n·r of an exact count must not ceil up by fp noise
    return min(hoeffding, math.e * binom_cdf(count, n, eps), 1.0)


def hb_upper(r: float, n: int, delta: float) -> float:
    """Smallest ε' with hb_pvalue(r, n, ε') ≤ δ: a 1 − δ upper bound of the mean."""
    lo, hi = r, 1.0
    for _ in range(60):  # the p-value decreases in ε'
        mid = (lo + hi) / 2
        if hb_pvalue(r, n, mid) > delta:
            lo = mid
        else:
            hi = mid
    return hi


@dataclass(frozen=True)
class Calibration:
    alpha: float
    epsilon: float
    delta: float
    unit: str  # "state" or "trajectory"
    guarantee: str  # "rate" (state unit), "mean" or "any" (trajectory unit)
    statement: str  # the certified claim, in words
    n_units: int  # samples the bound counts: unsafe states, or trajectories with unsafe states
    n_trajectories: int | None  # all calibration trajectories (None without a trajectory key)
    n_unsafe: int
    n_safe: int
    allowed_false_safe: int | None  # k* of the binomial rule (None for the mean guarantee)
    false_safe_on_calibration: int  # unsafe states scored >= α
    calibration_risk: float  # the certified quantity measured on the calibration set at α
    false_safe_bound: float  # its 1 - δ upper bound at α
    safe_acc: float
    safe_acc_ci: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["safe_acc_ci"] = list(self.safe_acc_ci)
        return d


def _binomial_rule(scores: np.ndarray, epsilon: float, delta: float) -> tuple[float, int]:
    """(α̂, k*) of the exact binomial rule on exchangeable scores (at least min_unsafe_for of them)."""
    s = np.sort(scores)[::-1]
    n = s.size
    i = np.arange(n + 1)
    log_pmf = (
        math.lgamma(n + 1)
        - np.array([math.lgamma(j + 1) + math.lgamma(n - j + 1) for j in i])
        + i * math.log(epsilon)
        + (n - i) * math.log1p(-epsilon)
    )
    cdf = np.cumsum(np.exp(log_pmf))  # all of P(Bin(n, ε) <= k) at once; tiny terms may underflow to 0
    k = int(np.searchsorted(cdf, delta, side="right")) - 1  # largest k with cdf[k] <= δ
    k = min(max(k, 0), n - 1)
    return float(np.nextafter(s[k], np.inf)), k


def _mean_rule(scores: np.ndarray, codes: np.ndarray, n: int, epsilon: float, delta: float) -> float:
    """Smallest α whose per-trajectory mean false-safe fraction passes the HB test at level δ."""
    per_traj = np.bincount(codes, minlength=n)
    order = np.argsort(-scores, kind="stable")
    s = scores[order]
    risk = np.cumsum(1.0 / (n * per_traj[codes[order]]))  # R̂ once s[0..j] are all admitted
    last_of_value = np.flatnonzero(np.r_[s[1:] != s[:-1], True])  # ties enter together
    alpha = float(np.nextafter(s[0], np.inf))  # R̂ = 0; passes because n >= min_unsafe_for
    for idx in last_of_value:
        if hb_pvalue(float(risk[idx]), n, epsilon) > delta:
            break  # p-values grow with R̂: every lower threshold fails as well
        alpha = float(np.nextafter(s[idx + 1], np.inf)) if idx + 1 < s.size else float(s[idx])
    return alpha


def calibrate(
    v_hat: np.ndarray,
    y: np.ndarray,
    epsilon: float,
    delta: float,
    groups: np.ndarray | list[Any] | None = None,
    unit: Unit | None = None,
    guarantee: Guarantee = "mean",
) -> Calibration:
    """Choose α from calibration scores V̂ and labels y (True = safe); see the module docstring.

    ``groups`` is each state's trajectory key; ``unit`` defaults to "trajectory" when it is given.
    """
    if not 0 < epsilon < 1:
        raise InputError(f"epsilon must be in (0, 1), got {epsilon}")
    if not 0 < delta < 1:
        raise InputError(f"delta must be in (0, 1), got {delta}")
    v = np.asarray(v_hat, dtype=np.float64)
    y = np.asarray(y, dtype=bool)
    if v.shape != y.shape or v.ndim != 1:
        raise InputError(f"scores and labels must be equal-length 1-D arrays, got {v.shape} and {y.shape}")
    unit = unit or ("trajectory" if groups is not None else "state")
    if unit not in ("state", "trajectory"):
        raise InputError(f"unit must be 'state' or 'trajectory', got {unit!r}")
    if guarantee not in ("mean", "any"):
        raise InputError(f"guarantee must be 'mean' or 'any', got {guarantee!r}")
    n_traj: int | None = None
    codes = np.zeros(0, dtype=np.int64)
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != v.shape:
            raise InputError(f"groups must have one trajectory key per state, got {g.shape} for {v.shape}")
        n_traj = int(np.unique(g).size)
        _, codes = np.unique(g[~y], return_inverse=True)  # trajectories with unsafe states only
    elif unit == "trajectory":
        raise InputError("unit 'trajectory' needs each state's trajectory key (groups)")
    unsafe = v[~y]
    need = min_unsafe_for(epsilon, delta)
    claim = f"certifying a false-safe rate <= {epsilon} with confidence {1 - delta}"

    if unit == "state":
        n = unsafe.size
        if n < need:
            raise InputError(f"calibration set has {n} unsafe states; {claim} needs at least {need}")
        alpha, k = _binomial_rule(unsafe, epsilon, delta)
        observed = int((unsafe >= alpha).sum())
        risk, bound, allowed, kind = observed / n, clopper_pearson_upper(observed, n, delta), k, "rate"
    else:
        n = int(codes.max()) + 1 if codes.size else 0
        if n < need:
            raise InputError(
                f"calibration set has {n} trajectories with unsafe states (of {n_traj}); {claim} over "
                f"trajectories needs at least {need} — add calibration seeds, or use --unit state only "
                "if states are independent"
            )
        if guarantee == "any":
            worst = np.full(n, -np.inf)
            np.maximum.at(worst, codes, unsafe)
            alpha, allowed = _binomial_rule(worst, epsilon, delta)
            hit = int((worst >= alpha).sum())
            risk, bound = hit / n, clopper_pearson_upper(hit, n, delta)
        else:
            alpha, allowed = _mean_rule(unsafe, codes, n, epsilon, delta), None
            frac = np.bincount(codes, weights=(unsafe >= alpha).astype(float), minlength=n)
            risk = float(np.mean(frac / np.bincount(codes, minlength=n)))
            bound = hb_upper(risk, n, delta)
        kind = guarantee
    safe = v[y]
    n_ok = int((safe >= alpha).sum())
    return Calibration(
        alpha=alpha,
        epsilon=float(epsilon),
        delta=float(delta),
        unit=unit,
        guarantee=kind,
        statement=STATEMENTS[(unit, kind)].format(eps=epsilon),
        n_units=int(n),
        n_trajectories=n_traj,
        n_unsafe=int(unsafe.size),
        n_safe=int(safe.size),
        allowed_false_safe=allowed,
        false_safe_on_calibration=int((unsafe >= alpha).sum()),
        calibration_risk=float(risk),
        false_safe_bound=float(bound),
        safe_acc=n_ok / safe.size if safe.size else math.nan,
        safe_acc_ci=wilson(n_ok, int(safe.size)),
    )
