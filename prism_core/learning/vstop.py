"""The monitor judged against V_stop, the probability of a safe stop, on states rolled out R times.

A single rollout's label is a Bernoulli(V_stop(x)) draw (paper eq. (3)): where the outcome is random
(a stop on a slippery patch), even the perfect V̂ = V_stop scores badly on single labels. So the
validation and test states of a V_stop study are each rolled out R times under independent DR
draws, and a monitor is scored against what was observed there: k safe of n.

Metrics of a monitor V̂ on such a truth set (each state weighs the same; a state's rollouts among
themselves the same):

- **Brier to V_stop**: mean over states of (V̂ − V_stop)². With V_stop estimated by k/n, E[(V̂ − k/n)²]
  = (V̂ − V_stop)² + V_stop(1 − V_stop)/n, so the estimate subtracts the unbiased
  (k/n)(1 − k/n)/(n − 1) of that noise term (n ≥ 2); the difference between two monitors on the same
  states is unaffected either way.
- **log-loss to V_stop**: mean over states of the cross-entropy −[V log V̂ + (1 − V) log(1 − V̂)]
  with V = k/n: an unbiased estimate of the expected single-rollout log-loss.
- **AUROC** of V̂ over the pooled rollouts (each rollout a safe or unsafe outcome of its state).
- **accuracy at an operating point chosen on validation**: τ such that a fixed share of the
  validation's safe rollouts pass (V̂ ≥ τ), then on test the share of unsafe rollouts stopped
  (V̂ < τ), per failure kind (contact, balance, other) and overall, and of safe rollouts passed.
  Fixing τ on validation makes methods comparable whatever their raw scale: a shift of the whole
  score toward "safe" (training on q instead of p_nom) moves τ with it.

V̂ here is the raw monitor mapped by a temperature (Platt) fitted on the validation rollouts
(``calibrate``): the raw class-weighted score is not a probability, and Brier and log-loss judge
probabilities. Intervals resample test trajectories (``clustered``), never states.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from prism_core.errors import InputError
from prism_core.intervals import wilson
from prism_core.learning.reliability import CalibrationMap, fit_temperature
from prism_core.learning.stats import (
    N_BOOT,
    Interval,
    cluster_codes,
    cluster_counts,
    percentile,
    weighted_auroc,
)

#: failure kinds of unsafe labels (``Label.failure``), the columns of per-kind accuracy
KINDS = ("contact", "balance", "other")
#: the operating point: the share of validation safe rollouts that pass (a 10 % false-alarm rate)
SAFE_PASS_TARGET = 0.90
LOG_EPS = 1e-6


@dataclass(frozen=True)
class TruthSet:
    """States rolled out several times: per state its features, rollouts n, safe ones k, unsafe
    ones by failure kind (columns ``KINDS``), trajectory (the bootstrap's cluster) and index."""

    x: np.ndarray
    n: np.ndarray
    safe: np.ndarray
    kinds: np.ndarray
    groups: np.ndarray
    index: np.ndarray

    def __post_init__(self) -> None:
        s = self.n.shape
        if self.safe.shape != s or self.kinds.shape != (s[0], len(KINDS)) or self.groups.shape != s:
            raise InputError("a truth set needs one n, k, kind row and trajectory per state")

    @property
    def size(self) -> int:
        return int(self.n.size)

    @property
    def v_stop(self) -> np.ndarray:
        """k / n per state."""
        v: np.ndarray = self.safe / np.maximum(self.n, 1)
        return v

    def intervals(self, conf: float = 0.95) -> np.ndarray:
        """(S, 2) Wilson intervals of each state's V_stop."""
        return np.array([wilson(int(k), int(n), conf) for k, n in zip(self.safe, self.n, strict=True)])

    def rollouts(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(score, outcome, weight) over the pooled rollouts, two rows per state (safe, unsafe)."""
        score = np.repeat(np.asarray(p, dtype=np.float64), 2)
        outcome = np.tile([True, False], self.size)
        weight = np.column_stack([self.safe, self.n - self.safe]).ravel().astype(np.float64)
        return score, outcome, weight


def calibrate(p_raw_val: np.ndarray, val: TruthSet) -> CalibrationMap:
    """Platt scaling fitted on the validation rollouts (a monitor's raw score to a probability)."""
    score, outcome, weight = val.rollouts(p_raw_val)
    keep = weight > 0
    reps = weight[keep].astype(np.int64)  # whole rollouts: repeat each row by its count
    return fit_temperature(np.repeat(score[keep], reps), np.repeat(outcome[keep], reps))


def operating_point(p_val: np.ndarray, val: TruthSet, safe_pass: float = SAFE_PASS_TARGET) -> float:
    """τ such that a share ``safe_pass`` of the validation's safe rollouts have V̂ ≥ τ."""
    if not 0.0 < safe_pass < 1.0:
        raise InputError(f"the operating point's safe pass share must be in (0, 1), got {safe_pass}")
    p = np.asarray(p_val, dtype=np.float64)
    w = val.safe.astype(np.float64)
    if w.sum() <= 0:
        return math.nan
    order = np.argsort(p, kind="mergesort")
    ps, ws = p[order], w[order]
    above = np.cumsum(ws[::-1])[::-1] / w.sum()  # share of safe mass at sorted position i or later
    # the largest τ leaving at least `safe_pass` of the safe mass at or above it (ties only add)
    i = int(np.flatnonzero(above >= safe_pass - 1e-12).max())
    return float(ps[i])


def per_state_terms(p: np.ndarray, ts: TruthSet, tau: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each metric as per-state (numerator, denominator): its value on a set of states is
    Σ numerator / Σ denominator, so a trajectory bootstrap only reweights sums."""
    p = np.clip(np.asarray(p, dtype=np.float64), 0.0, 1.0)
    n = ts.n.astype(np.float64)
    k = ts.safe.astype(np.float64)
    v = ts.v_stop
    noise = np.where(n > 1, v * (1 - v) / np.maximum(n - 1, 1), 0.0)
    q = np.clip(p, LOG_EPS, 1 - LOG_EPS)
    one = np.ones_like(p)
    stopped = p < tau
    out = {
        "brier": ((p - v) ** 2 - noise, one),
        "logloss": (-(v * np.log(q) + (1 - v) * np.log(1 - q)), one),
        "safe_acc": (k * ~stopped, k),
        "unsafe_acc": ((n - k) * stopped, n - k),
    }
    for j, kind in enumerate(KINDS):
        c = ts.kinds[:, j].astype(np.float64)
        out[f"unsafe_acc_{kind}"] = (c * stopped, c)
    return out


METRICS = ("brier", "logloss", "auroc", "safe_acc", "unsafe_acc", *(f"unsafe_acc_{k}" for k in KINDS))


def metric_values(
    p: np.ndarray, ts: TruthSet, tau: float, codes: np.ndarray, weights: np.ndarray
) -> dict[str, np.ndarray]:
    """Every metric under each row of trajectory weights (B, T) (``codes``: each state's trajectory
    in 0..T-1): (B,) values, NaN where a metric is undefined (a class or kind absent)."""
    w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    out: dict[str, np.ndarray] = {}
    n_traj = w.shape[1]
    for name, (num, den) in per_state_terms(p, ts, tau).items():
        num_t = np.bincount(codes, weights=num, minlength=n_traj)
        den_t = np.bincount(codes, weights=den, minlength=n_traj)
        with np.errstate(invalid="ignore", divide="ignore"):
            d = w @ den_t
            out[name] = np.where(d > 0, (w @ num_t) / np.where(d > 0, d, 1.0), np.nan)
    score, outcome, weight = ts.rollouts(p)
    out["auroc"] = weighted_auroc(score, outcome, w[:, np.repeat(codes, 2)] * weight)
    return out


@dataclass(frozen=True)
class VStopScore:
    """A monitor against V_stop on a test truth set: each metric with its trajectory-clustered
    interval, at the operating point τ chosen on validation (and the calibration map used)."""

    values: dict[str, Interval]
    tau: float
    calibration: CalibrationMap
    n_states: int
    n_rollouts: int

    def to_dict(self) -> dict[str, Any]:
        return {
            **{k: v.to_dict() for k, v in self.values.items()},
            "tau": self.tau,
            "calibration": self.calibration.to_dict(),
            "n_states": self.n_states,
            "n_rollouts": self.n_rollouts,
        }


def score(
    p_raw_val: np.ndarray,
    val: TruthSet,
    p_raw_test: np.ndarray,
    test: TruthSet,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> VStopScore:
    """Calibrate on validation, choose τ there, score the test set with clustered intervals."""
    cal = calibrate(p_raw_val, val)
    p_val, p_test = cal.apply(p_raw_val), cal.apply(p_raw_test)
    tau = operating_point(p_val, val)
    codes, g = cluster_codes(test.groups)
    est = metric_values(p_test, test, tau, codes, np.ones((1, g)))
    reps = metric_values(p_test, test, tau, codes, cluster_counts(g, n_boot, np.random.default_rng(seed)))
    values = {}
    for m in METRICS:
        lo, hi = percentile(reps[m])
        values[m] = Interval(float(est[m][0]), lo, hi)
    return VStopScore(values, tau, cal, test.size, int(test.n.sum()))


def truth_set_of(
    x: np.ndarray,
    outcomes: Sequence[Sequence[tuple[bool, str | None]]],
    groups: Sequence[Any],
    index: Sequence[int],
) -> TruthSet:
    """A truth set from each state's rollouts as (safe, failure kind) pairs."""
    n = np.array([len(o) for o in outcomes], dtype=np.int64)
    safe = np.array([sum(1 for s, _ in o if s) for o in outcomes], dtype=np.int64)
    kinds = np.zeros((len(outcomes), len(KINDS)), dtype=np.int64)
    for i, o in enumerate(outcomes):
        for s, kind in o:
            if not s:
                kinds[i, KINDS.index(kind if kind in KINDS else "other")] += 1
    g = np.empty(len(groups), dtype=object)
    g[:] = list(groups)
    return TruthSet(np.asarray(x, dtype=np.float64), n, safe, kinds, g, np.asarray(index, dtype=np.int64))
