"""Monitor quality on labeled states: the columns of the paper's Tables I-IV, with intervals.

Conventions (y True = safe, V̂ ≥ α = predicted safe):
- Safe accuracy = P(predicted safe | truly safe);  Unsafe accuracy = P(predicted unsafe | truly unsafe).
- False-safe rate = P(predicted safe | truly unsafe) = 1 − Unsafe accuracy: the dangerous error.
- Unsafe ratio = fraction of labels that are unsafe.
- AUROC of V̂ for separating safe from unsafe (Mann-Whitney, ties count one half).
Intervals: with ``groups`` (each state's trajectory) they are trajectory-clustered bootstrap
intervals (prism_core.learning.stats), the default everywhere states are labeled along trajectories; without
groups, Wilson score intervals, valid only where states are independent. ``ci_method`` says which.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from prism_core.errors import InputError
from prism_core.intervals import wilson
from prism_core.learning.stats import cluster_codes, clustered_auroc, clustered_ratio


def auroc(scores: np.ndarray, y: np.ndarray) -> float:
    """P(score of a random safe state > that of a random unsafe one); NaN if a class is absent."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(y, dtype=bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(s.size, dtype=np.float64)
    sorted_s = s[order]
    # average ranks over ties
    i = 0
    while i < s.size:
        j = i
        while j + 1 < s.size and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2 + 1
        i = j + 1
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2
    return float(u / (n_pos * n_neg))


@dataclass(frozen=True)
class Metrics:
    """Quality of one monitor at one α on one labeled set."""

    alpha: float
    n: int
    n_safe: int
    n_unsafe: int
    unsafe_ratio: float
    safe_acc: float
    unsafe_acc: float
    false_safe_rate: float
    accuracy: float
    auroc: float
    safe_acc_ci: tuple[float, float]
    unsafe_acc_ci: tuple[float, float]
    false_safe_ci: tuple[float, float]
    #: "trajectory-bootstrap" (clusters = trajectories) or "wilson" (states independent)
    ci_method: str = "wilson"
    #: AUROC's interval (trajectory bootstrap); None without groups
    auroc_ci: tuple[float, float] | None = None
    n_groups: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("safe_acc_ci", "unsafe_acc_ci", "false_safe_ci", "auroc_ci"):
            d[k] = None if d[k] is None else list(d[k])
        return d


def _ratio(k: int, n: int) -> float:
    return k / n if n else math.nan


def evaluate(
    v_hat: np.ndarray,
    y: np.ndarray,
    alpha: float = 0.5,
    conf: float = 0.95,
    groups: Sequence[Any] | np.ndarray | None = None,
    seed: int = 0,
) -> Metrics:
    """Metrics of scores V̂ against labels y (True = safe) at threshold α.

    ``groups`` (one trajectory key per state) switches every interval to the trajectory-clustered
    bootstrap; without it the intervals are Wilson (states independent)."""
    v = np.asarray(v_hat, dtype=np.float64)
    y = np.asarray(y, dtype=bool)
    if v.shape != y.shape or v.ndim != 1:
        raise InputError(f"scores and labels must be equal-length 1-D arrays, got {v.shape} and {y.shape}")
    pred_safe = v >= alpha
    n_safe, n_unsafe = int(y.sum()), int((~y).sum())
    tp_safe = int((pred_safe & y).sum())
    tp_unsafe = int((~pred_safe & ~y).sum())
    false_safe = n_unsafe - tp_unsafe
    cis: dict[str, Any] = {
        "safe_acc_ci": wilson(tp_safe, n_safe, conf),
        "unsafe_acc_ci": wilson(tp_unsafe, n_unsafe, conf),
        "false_safe_ci": wilson(false_safe, n_unsafe, conf),
    }
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != y.shape:
            raise InputError(f"groups must have one trajectory key per state, got {g.shape} for {y.shape}")
        cis = _clustered_cis(v, y, pred_safe, g, conf, seed)
    return Metrics(
        alpha=float(alpha),
        n=int(y.size),
        n_safe=n_safe,
        n_unsafe=n_unsafe,
        unsafe_ratio=_ratio(n_unsafe, y.size),
        safe_acc=_ratio(tp_safe, n_safe),
        unsafe_acc=_ratio(tp_unsafe, n_unsafe),
        false_safe_rate=_ratio(false_safe, n_unsafe),
        accuracy=_ratio(tp_safe + tp_unsafe, y.size),
        auroc=auroc(v, y),
        **cis,
    )


def _clustered_cis(
    v: np.ndarray, y: np.ndarray, pred_safe: np.ndarray, g: np.ndarray, conf: float, seed: int
) -> dict[str, Any]:
    safe, unsafe = y.astype(float), (~y).astype(float)
    # one seed for the three ratios: their replicates resample the same trajectories
    s = clustered_ratio((pred_safe & y).astype(float), safe, g, conf=conf, seed=seed)
    u = clustered_ratio((~pred_safe & ~y).astype(float), unsafe, g, conf=conf, seed=seed)
    f = clustered_ratio((pred_safe & ~y).astype(float), unsafe, g, conf=conf, seed=seed)
    a = clustered_auroc(v, y, g, conf=conf, seed=seed)
    return {
        "safe_acc_ci": (s.lo, s.hi),
        "unsafe_acc_ci": (u.lo, u.hi),
        "false_safe_ci": (f.lo, f.hi),
        "auroc_ci": (a.lo, a.hi),
        "ci_method": "trajectory-bootstrap",
        "n_groups": cluster_codes(g)[1],
    }


def alpha_sweep(
    v_hat: np.ndarray,
    y: np.ndarray,
    alphas: Sequence[float] | np.ndarray,
    groups: Sequence[Any] | np.ndarray | None = None,
) -> list[Metrics]:
    """Metrics at each α (Table IV); trajectory-clustered intervals when ``groups`` is given."""
    return [evaluate(v_hat, y, a, groups=groups) for a in alphas]


def pct(x: float, digits: int = 1) -> str:
    """A proportion as a percentage string for tables; '—' for NaN."""
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.{digits}f}"
