"""Statistics over repeated campaigns: Table I as mean ± spread, the pre-registered headline, paired
differences. Every interval resamples the independent units: campaigns (each its own trajectory
stream) and, jointly, the trajectories of the shared validation or test set.

**The pre-registered headline** (fixed before looking at any result):

- *labels to reach the full-exposure baseline*: in campaign r, the first PRISM iteration k*_r whose
  **validation** metric (Unsafe accuracy; AUROC likewise) reaches the full-exposure uniform
  baseline's validation metric. The test set is never used to choose k*. L_r = PRISM's labels at
  k*_r (∞ if no iteration reaches it), B_r = the baseline's labels. The headline ratio is
  Σ_r L_r / Σ_r B_r, with a 95 % bootstrap interval resampling campaigns and validation
  trajectories jointly (k*_r is re-chosen in every replicate). A ratio < 1 with its upper end
  < 1 says PRISM needs fewer labels than uniform to reach uniform's accuracy.
- *confirmation on the test set*: at the k*_r chosen on validation, PRISM's test metric minus the
  baseline's, paired per campaign (same test states), mean over the campaigns that reached it.
- *paired differences at equal labels*: PRISM's final iteration minus the matched-volume uniform
  baseline (the fewest trajectories whose uniform labels reach PRISM's count), per campaign on the
  same test states, mean over campaigns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.learning.stats import N_BOOT, Interval, cluster_counts, percentile, weighted_auroc

METRICS = ("safe_acc", "unsafe_acc", "false_safe_rate", "auroc")
HEADLINE_METRICS = ("unsafe_acc", "auroc")


@dataclass
class Scored:
    """One monitor's scores on one labeled set, with each state's trajectory (its cluster)."""

    v: np.ndarray
    y: np.ndarray  # True = safe
    traj: np.ndarray
    alpha: float
    index: np.ndarray | None = None  # each state's index in its trajectory (risk weights need it)

    def codes(self, keys: Sequence[TrajectoryKey]) -> np.ndarray:
        pos = {k: i for i, k in enumerate(keys)}
        return np.array([pos[t] for t in self.traj], dtype=np.int64)


def scored(planner: Any, store: Any, monitor: Any, requests: Sequence[Any]) -> Scored:
    """``monitor`` on the stored labels of ``requests`` (excluded labels left out, as in training)."""
    labels = store.get_labels(requests)
    kept = [r for r in requests if r in labels and not planner.excluded(labels[r])]
    x, y, g = planner.xyg(store, kept, keep_excluded=True)
    idx = np.array([r.state_index for r in kept], dtype=np.int64)
    v = monitor.predict(x) if len(kept) else np.zeros(0)
    return Scored(v, y, g, planner.cfg.alpha, idx)


@dataclass
class Evaluated:
    """A monitor of one campaign (a PRISM iteration or a baseline) on validation and test."""

    name: str
    n_labels: int
    n_trajectories: int
    val: Scored
    test: Scored


def metric_under(s: Scored, codes: np.ndarray, weights: np.ndarray, metric: str) -> np.ndarray:
    """``metric`` of ``s`` under each row of trajectory weights (R, T): (R,) values (NaN if undefined)."""
    w = np.atleast_2d(weights)[:, codes]  # (R, N) state weights
    if metric == "auroc":
        return weighted_auroc(s.v, s.y, w)
    passed = s.v >= s.alpha
    if metric == "safe_acc":
        num, den = w @ (passed & s.y), w @ s.y.astype(float)
    elif metric == "unsafe_acc":
        num, den = w @ (~passed & ~s.y), w @ (~s.y).astype(float)
    elif metric == "false_safe_rate":
        num, den = w @ (passed & ~s.y), w @ (~s.y).astype(float)
    else:
        raise ValueError(f"unknown metric {metric!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


class Resampler:
    """Joint bootstrap draws of campaigns and of the shared set's trajectories, fixed per seed."""

    def __init__(
        self, n_campaigns: int, traj_keys: Sequence[TrajectoryKey], n_boot: int = N_BOOT, seed: int = 0
    ):
        rng = np.random.default_rng(seed)
        self.keys = list(traj_keys)
        self.campaigns = cluster_counts(n_campaigns, n_boot, rng)  # (B, R)
        self.trajs = cluster_counts(len(self.keys), n_boot, rng)  # (B, T)
        self.n_boot = n_boot

    def per_monitor(self, s: Scored, metric: str) -> tuple[float, np.ndarray]:
        """(estimate, (B,) replicates) of one monitor's metric under the trajectory draws."""
        codes = s.codes(self.keys)
        est = float(metric_under(s, codes, np.ones(len(self.keys)), metric)[0])
        return est, metric_under(s, codes, self.trajs, metric)


def campaign_mean(values: np.ndarray, reps: np.ndarray, draws: np.ndarray) -> Interval:
    """Mean over campaigns of a per-campaign statistic: values (R,), replicates (B, R), draws (B, R)."""
    ok = np.isfinite(values)
    est = float(np.mean(values[ok])) if ok.any() else math.nan
    with np.errstate(invalid="ignore"):
        fin = np.isfinite(reps)
        num = np.where(fin, reps, 0.0) * draws
        den = (fin * draws).sum(axis=1)
        boot = np.where(den > 0, num.sum(axis=1) / np.maximum(den, 1e-300), np.nan)
    lo, hi = percentile(boot)
    return Interval(est, lo, hi)


def summarize(
    rows_by_campaign: Sequence[Sequence[Evaluated]],
    test_keys: Sequence[TrajectoryKey],
    *,
    n_boot: int,
    seed: int,
) -> list[dict[str, Any]]:
    """Per position (iteration or baseline): mean, sd and 95 % interval of each test metric."""
    n_camp = len(rows_by_campaign)
    rs = Resampler(n_camp, test_keys, n_boot, seed)
    out = []
    for pos in range(len(rows_by_campaign[0])):
        evs = [c[pos] for c in rows_by_campaign]
        entry: dict[str, Any] = {
            "name": evs[0].name,
            "n_labels": _mean_sd([e.n_labels for e in evs]),
            "n_trajectories": evs[0].n_trajectories,
            "unsafe_ratio_test": float(np.mean([np.mean(~e.test.y) for e in evs])),
        }
        for m in METRICS:
            vals, reps = [], []
            for e in evs:
                est, rep = rs.per_monitor(e.test, m)
                vals.append(est)
                reps.append(rep)
            v = np.array(vals)
            ci = campaign_mean(v, np.stack(reps, axis=1), rs.campaigns)
            entry[m] = {
                "mean": ci.estimate,
                "sd": float(np.nanstd(v, ddof=1)) if n_camp > 1 else math.nan,
                "ci": [ci.lo, ci.hi],
                "per_campaign": v.tolist(),
            }
        out.append(entry)
    return out


def _mean_sd(x: Sequence[float]) -> dict[str, float]:
    a = np.asarray(x, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if a.size > 1 else math.nan}


def _first_reaching(prism: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Index of the first iteration with prism[..., k] >= target[...] (-1 if none). prism (..., K)."""
    hit = prism >= target[..., None] - 1e-12
    first = np.argmax(hit, axis=-1)
    return np.where(hit.any(axis=-1), first, -1)


@dataclass
class CampaignMonitors:
    """What the headline needs of one campaign."""

    prism: list[Evaluated]
    base_exp: Evaluated
    base_vol: Evaluated


def headline(
    campaigns: Sequence[CampaignMonitors],
    val_keys: Sequence[TrajectoryKey],
    test_keys: Sequence[TrajectoryKey],
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> dict[str, Any]:
    """The pre-registered statistics of the module docstring, for Unsafe accuracy and AUROC."""
    n_camp = len(campaigns)
    out: dict[str, Any] = {"n_campaigns": n_camp, "n_boot": n_boot, "chosen_on": "validation"}
    labels = np.array([[e.n_labels for e in c.prism] for c in campaigns], dtype=float)  # (R, K)
    base_labels = np.array([c.base_exp.n_labels for c in campaigns], dtype=float)
    for metric in HEADLINE_METRICS:
        rv = Resampler(n_camp, val_keys, n_boot, seed)
        # (R, K) point values and (B, R, K) replicates on validation; baseline (R,) and (B, R)
        pv, pr = _stack([[rv.per_monitor(e.val, metric) for e in c.prism] for c in campaigns])
        bv, br = _stack([[rv.per_monitor(c.base_exp.val, metric)] for c in campaigns])
        bv, br = bv[:, 0], br[:, :, 0]
        k_star = _first_reaching(pv, bv)  # (R,)
        reached = k_star >= 0
        need = np.where(reached, labels[np.arange(n_camp), np.maximum(k_star, 0)], np.inf)
        ratio = float(need.sum() / base_labels.sum())
        k_rep = _first_reaching(pr, br)  # (B, R)
        need_rep = np.where(k_rep >= 0, labels[np.arange(n_camp)[None, :], np.maximum(k_rep, 0)], np.inf)
        w = rv.campaigns
        with np.errstate(invalid="ignore"):
            # inf if a drawn campaign never reaches it; an undrawn one counts nothing (0 · inf = 0 here)
            ratio_rep = np.where(w > 0, w * need_rep, 0.0).sum(axis=1) / (w @ base_labels)
        lo, hi = _percentile_with_inf(ratio_rep)
        # the test set confirms (or not) at the iteration validation chose
        rt = Resampler(n_camp, test_keys, n_boot, seed + 1)
        diffs, diff_reps = np.full(n_camp, np.nan), np.full((n_boot, n_camp), np.nan)
        for r, c in enumerate(campaigns):
            if reached[r]:
                pe, prp = rt.per_monitor(c.prism[int(k_star[r])].test, metric)
                be, brp = rt.per_monitor(c.base_exp.test, metric)
                diffs[r], diff_reps[:, r] = pe - be, prp - brp
        conf = campaign_mean(diffs, diff_reps, rt.campaigns)
        out[metric] = {
            "statistic": "labels PRISM needs to reach the full-exposure uniform baseline "
            f"({metric}, iteration chosen on validation) / the baseline's labels",
            "ratio": ratio,
            "ratio_ci": [lo, hi],
            "share_of_replicates_reaching": float(np.mean(np.isfinite(ratio_rep))),
            "campaigns_reaching": int(reached.sum()),
            "per_campaign": [
                {
                    "iteration": int(k) if k >= 0 else None,
                    "prism_labels": float(n) if math.isfinite(n) else None,
                    "baseline_labels": float(b),
                    "baseline_val": float(t),
                    "test_difference": None if math.isnan(d) else float(d),
                }
                for k, n, b, t, d in zip(k_star, need, base_labels, bv, diffs, strict=True)
            ],
            "test_difference_at_chosen": conf.to_dict(),
        }
    out["equal_labels"] = paired_final(campaigns, test_keys, n_boot=n_boot, seed=seed + 2)
    return out


def paired_final(
    campaigns: Sequence[CampaignMonitors], test_keys: Sequence[TrajectoryKey], *, n_boot: int, seed: int
) -> dict[str, Any]:
    """PRISM's final iteration minus the matched-volume baseline, paired on the same test states."""
    rt = Resampler(len(campaigns), test_keys, n_boot, seed)
    out: dict[str, Any] = {
        "prism_labels": _mean_sd([c.prism[-1].n_labels for c in campaigns]),
        "baseline_labels": _mean_sd([c.base_vol.n_labels for c in campaigns]),
    }
    for metric in METRICS:
        d = np.zeros(len(campaigns))
        reps = np.zeros((n_boot, len(campaigns)))
        for r, c in enumerate(campaigns):
            pe, prp = rt.per_monitor(c.prism[-1].test, metric)
            be, brp = rt.per_monitor(c.base_vol.test, metric)
            d[r], reps[:, r] = pe - be, prp - brp
        out[metric] = campaign_mean(d, reps, rt.campaigns).to_dict() | {"per_campaign": d.tolist()}
    return out


def _stack(nested: list[list[tuple[float, np.ndarray]]]) -> tuple[np.ndarray, np.ndarray]:
    """[[(est, (B,) reps) per monitor] per campaign] -> (R, K) estimates, (B, R, K) replicates."""
    est = np.array([[e for e, _ in row] for row in nested])
    reps = np.stack([np.stack([r for _, r in row], axis=1) for row in nested], axis=1)
    return est, reps


def _percentile_with_inf(reps: np.ndarray, conf: float = 0.95) -> tuple[float, float]:
    """Percentile interval where +inf (target never reached) is a legitimate, largest value."""
    r = np.sort(np.asarray(reps, dtype=float)[~np.isnan(reps)])
    if r.size == 0:
        return (math.nan, math.nan)
    a = (1 - conf) / 2
    lo = r[min(r.size - 1, math.floor(a * (r.size - 1)))]
    hi = r[min(r.size - 1, math.ceil((1 - a) * (r.size - 1)))]
    return float(lo), float(hi)
