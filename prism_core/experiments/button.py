"""Two sections of the refine report: the calibrated V̂ and the risk at the button.

**Calibration.** For each campaign's final PRISM monitor a map (identity, temperature, isotonic)
is chosen on the validation set by cross-fitted ECE (prism_core.learning.reliability.choose_map) and applied
to the test set; the report gives ECE and Brier before and after (pooled over campaigns, with a
test-trajectory bootstrap interval) and the decision threshold α on the calibrated scale: V̂_raw ≥ α
is the same decision as V̂_cal ≥ map(α) for a strictly increasing map (temperature); an isotonic
map is flat in places, so there the calibrated decision is stated with its own test metrics.

**Risk at the button** (prism_core.learning.risk). Monitor V̂_k of campaign r is judged twice under the
nominal trigger distribution: on the uniformly labeled held-out test trajectories, and on the
labels PRISM itself drew at iteration k + 1 with V̂_k's proposal (fresh trajectories, never trained
on by V̂_k), importance-weighted. Pooled over every (r, k) with k < K, both estimate the same mean
risk of a PRISM monitor, so their intervals should overlap. Test trajectories are shared by all
pairs, so their bootstrap resamples test trajectories; PRISM's runs are all distinct.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from prism_core.campaign.keys import LabelKey
from prism_core.campaign.store import CampaignStore
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.experiments.evidence import Scored, scored
from prism_core.learning.metrics import evaluate
from prism_core.learning.reliability import (
    N_BINS,
    CalibrationChoice,
    brier,
    choose_map,
    ece,
    reliability_bins,
)
from prism_core.learning.risk import ButtonRisk, button_risk, design_weights, intervals_overlap
from prism_core.learning.stats import Interval, bootstrap_statistic, cluster_codes

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure


def weighted_ece(p: np.ndarray, y: np.ndarray, w: np.ndarray, n_bins: int = N_BINS) -> float:
    b = np.clip((p * n_bins).astype(np.int64), 0, n_bins - 1)
    cnt = np.bincount(b, weights=w, minlength=n_bins)
    sp = np.bincount(b, weights=w * p, minlength=n_bins)
    sy = np.bincount(b, weights=w * y, minlength=n_bins)
    tot = cnt.sum()
    return float(np.abs(sy - sp).sum() / tot) if tot > 0 else math.nan


def _clustered_score(fn: Any, p: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int) -> Interval:
    codes, g = cluster_codes(groups)
    yf = y.astype(float)
    return bootstrap_statistic(g, lambda c: fn(p, yf, c[codes]), n_boot=1000, seed=seed)


def _wbrier(p: np.ndarray, y: np.ndarray, w: np.ndarray) -> float:
    return float(np.sum(w * (p - y) ** 2) / w.sum()) if w.sum() > 0 else math.nan


@dataclass
class CalibratedMonitor:
    choice: CalibrationChoice
    raw_test: Scored
    cal_test: np.ndarray
    alpha_calibrated: float


def calibrate_final(val: Scored, test: Scored) -> CalibratedMonitor:
    """Choose the map on ``val`` (raw scores), apply it to ``test``."""
    choice = choose_map(val.v, val.y, val.traj)
    alpha_cal = float(choice.map.apply(np.array([val.alpha]))[0])
    return CalibratedMonitor(choice, test, choice.map.apply(test.v), alpha_cal)


def calibration_section(cals: Sequence[CalibratedMonitor], seed: int = 0) -> dict[str, Any]:
    """ECE / Brier before and after on the test set, pooled over campaigns (clusters: the shared
    test trajectories)."""
    raw = np.concatenate([c.raw_test.v for c in cals])
    cal = np.concatenate([c.cal_test for c in cals])
    y = np.concatenate([c.raw_test.y for c in cals])
    # the campaigns' monitors differ, but they share the test trajectories: those are the clusters
    groups = np.concatenate([list(c.raw_test.traj) for c in cals])
    alpha = cals[0].raw_test.alpha
    per = []
    for c in cals:
        m_raw = evaluate(c.raw_test.v, c.raw_test.y, alpha)
        m_cal = evaluate(c.cal_test, c.raw_test.y, c.alpha_calibrated)
        per.append(
            {
                "map": c.choice.to_dict(),
                "alpha_calibrated": c.alpha_calibrated,
                "test_ece_raw": ece(c.raw_test.v, c.raw_test.y),
                "test_ece_calibrated": ece(c.cal_test, c.raw_test.y),
                "test_brier_raw": brier(c.raw_test.v, c.raw_test.y),
                "test_brier_calibrated": brier(c.cal_test, c.raw_test.y),
                "unsafe_acc_raw_at_alpha": m_raw.unsafe_acc,
                "unsafe_acc_calibrated_at_alpha_calibrated": m_cal.unsafe_acc,
                "safe_acc_raw_at_alpha": m_raw.safe_acc,
                "safe_acc_calibrated_at_alpha_calibrated": m_cal.safe_acc,
            }
        )
    out = {
        "alpha_raw": alpha,
        "alpha_calibrated": {
            "per_campaign": [c.alpha_calibrated for c in cals],
            "mean": float(np.mean([c.alpha_calibrated for c in cals])),
        },
        "kinds_chosen": [c.choice.map.kind for c in cals],
        "test_ece_raw": _clustered_score(weighted_ece, raw, y, groups, seed).to_dict(),
        "test_ece_calibrated": _clustered_score(weighted_ece, cal, y, groups, seed).to_dict(),
        "test_brier_raw": _clustered_score(_wbrier, raw, y, groups, seed).to_dict(),
        "test_brier_calibrated": _clustered_score(_wbrier, cal, y, groups, seed).to_dict(),
        "high_confidence_false_safe": {
            # the overconfidence the issue saw: unsafe test states the monitor scores >= 0.95
            "raw": float(np.mean(raw[~y] >= 0.95)) if (~y).any() else math.nan,
            "calibrated": float(np.mean(cal[~y] >= 0.95)) if (~y).any() else math.nan,
        },
        "bins_raw": {k: v.tolist() for k, v in reliability_bins(raw, y).items()},
        "bins_calibrated": {k: v.tolist() for k, v in reliability_bins(cal, y).items()},
        "per_campaign": per,
    }
    return out


def reliability_figure(section: dict[str, Any], title: str) -> Figure:
    """The refine report's diagram: the final monitors on the test set, raw and calibrated."""
    return reliability_diagram(
        section["bins_raw"],
        section["bins_calibrated"],
        (section["test_ece_raw"]["estimate"], section["test_ece_calibrated"]["estimate"]),
        section["alpha_calibrated"]["mean"],
        title,
        judged_on="test",
    )


def reliability_diagram(
    bins_raw: dict[str, Any],
    bins_calibrated: dict[str, Any],
    eces: tuple[float, float],
    alpha_calibrated: float,
    title: str,
    judged_on: str,
) -> Figure:
    """Observed safe frequency against mean V̂ per bin (raw and calibrated), and the bin counts.

    ``bins_*`` are ``reliability_bins`` outputs (arrays or lists); ``eces`` = (raw, calibrated);
    ``judged_on`` names the labeled states the frequencies come from (test, validation)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 4), gridspec_kw={"width_ratios": [3, 2]})
    ax[0].plot([0, 1], [0, 1], color="gray", ls=":", lw=1, label="perfectly calibrated")
    for b, e, name, mk, shift in (
        (bins_raw, eces[0], "raw V̂", "o--", -0.02),
        (bins_calibrated, eces[1], "calibrated V̂", "s-", 0.02),
    ):
        mp, fr, n = np.array(b["mean_p"], float), np.array(b["freq"], float), np.array(b["count"], float)
        ok = n > 0
        ax[0].plot(mp[ok], fr[ok], mk, ms=4, label=f"{name} (ECE {e:.3f})")
        centres = (np.array(b["edges"][:-1]) + np.array(b["edges"][1:])) / 2
        ax[1].bar(centres + shift, n, width=0.04, label=name)
    ax[0].axvline(alpha_calibrated, color="k", lw=0.8, ls="--", label="α (calibrated scale)")
    ax[0].set_xlabel("predicted P(safe stop) (bin mean)")
    ax[0].set_ylabel(f"observed safe frequency ({judged_on})")
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3)
    ax[1].set_yscale("log")
    ax[1].set_xlabel("V̂ bin")
    ax[1].set_ylabel(f"{judged_on} states")
    ax[1].legend(fontsize=7)
    fig.suptitle(title)
    return fig


# -- risk at the button ---------------------------------------------------------------------------


@dataclass
class RiskPair:
    """Monitor V̂_k of campaign r: its test scores and the importance-sampled labels of k + 1."""

    campaign: int
    iteration: int
    test: Scored
    test_lengths: dict[TrajectoryKey, int]
    prism: Scored
    prism_keys: list[LabelKey]
    prism_lengths: dict[TrajectoryKey, int]
    prism_kind: list[str]  # "coarse" | "fine" per PRISM label


def _stored_trajectory(store: CampaignStore, key: TrajectoryKey) -> Trajectory:
    traj = store.get_trajectory(key)
    assert traj is not None, key  # labels are stored only for trajectories stored before them
    return traj


def pair_labels(
    planner: Any, store: CampaignStore, monitor: Any, k_next: int
) -> tuple[Scored, list[LabelKey], dict[TrajectoryKey, int], list[str]]:
    """PRISM's labels of iteration k_next (drawn with monitor k_next - 1's proposal), scored by it."""
    chosen = planner.refinement(store, k_next).requests
    labels = store.get_labels(chosen)
    keys = [r for r in chosen if not planner.excluded(labels[r])]
    s = scored(planner, store, monitor, keys)
    lengths = {t: len(_stored_trajectory(store, t)) for t in dict.fromkeys(r.trajectory for r in keys)}
    stride = planner.cfg.coarse_stride
    kind = ["coarse" if r.state_index % stride == 0 else "fine" for r in keys]
    return s, keys, lengths, kind


def risk_section(pairs: Sequence[RiskPair], alpha: float, seed: int = 0) -> dict[str, Any]:
    """The two estimates, pooled over pairs, with the labels' proposal densities."""
    # held-out uniform test labels: clusters = test trajectories (shared by every pair)
    tv, ty, tg, tr, tw = [], [], [], [], []
    pv, py, pg, pw, pq = [], [], [], [], []
    records = []
    for p in pairs:
        w, _ = design_weights(list(p.test.traj), _indices(p.test), p.test_lengths)
        tv.append(p.test.v)
        ty.append(p.test.y)
        tg += list(p.test.traj)
        tr += [f"{p.campaign}/{p.iteration}/{t}" for t in p.test.traj]  # one run per (monitor, trajectory)
        tw.append(w)
        w2, q2 = design_weights(
            [k.trajectory for k in p.prism_keys], [k.state_index for k in p.prism_keys], p.prism_lengths
        )
        pv.append(p.prism.v)
        py.append(p.prism.y)
        pg += [f"{p.campaign}/{k.trajectory}" for k in p.prism_keys]
        pw.append(w2)
        pq.append(q2)
        for key, kind, wt, q, v, safe in zip(
            p.prism_keys, p.prism_kind, w2, q2, p.prism.v, p.prism.y, strict=True
        ):
            records.append(
                {
                    "campaign": p.campaign,
                    "monitor_iteration": p.iteration,
                    "trajectory": str(key.trajectory),
                    "state_index": key.state_index,
                    "dr_seed": key.dr_seed,
                    "kind": kind,
                    "proposal_density": float(q),
                    "weight": float(wt),
                    "v_hat": float(v),
                    "safe": bool(safe),
                }
            )
    test = button_risk(
        np.concatenate(tv),
        np.concatenate(ty),
        np.array(tr, dtype=object),
        np.concatenate(tw),
        alpha,
        source="uniform held-out test",
        resolution="test stride",
        clusters=np.array(tg, dtype=object),
        seed=seed,
    )
    v_all, y_all = np.concatenate(pv), np.concatenate(py)
    prism = button_risk(
        v_all,
        y_all,
        np.array(pg, dtype=object),
        np.concatenate(pw),
        alpha,
        source="PRISM importance-sampled (self-normalized)",
        resolution="coarse + fine windows",
        seed=seed,
    )
    naive = button_risk(
        v_all,
        y_all,
        np.array(pg, dtype=object),
        np.ones(v_all.size),
        alpha,
        source="PRISM labels, unweighted (biased: for contrast)",
        resolution="coarse + fine windows",
        seed=seed,
    )
    agree = {
        name: intervals_overlap(getattr(test, name), getattr(prism, name))
        for name in ("p_unsafe_given_pass", "p_false_safe", "p_unsafe")
    }
    return {
        "alpha": alpha,
        "n_pairs": len(pairs),
        "uniform": test.to_dict(),
        "prism_weighted": prism.to_dict(),
        "prism_unweighted": naive.to_dict(),
        "intervals_overlap": agree,
        "labels": records,
    }


def final_risk(
    test_scored: Sequence[Scored], lengths: dict[str, int], alpha: float, seed: int = 0
) -> ButtonRisk:
    """The risk at the button of every campaign's final monitor on the test set (pooled)."""
    v = np.concatenate([s.v for s in test_scored])
    y = np.concatenate([s.y for s in test_scored])
    runs = np.concatenate([[f"{i}/{t}" for t in s.traj] for i, s in enumerate(test_scored)])
    traj = np.concatenate([list(s.traj) for s in test_scored])
    w = np.concatenate([design_weights(list(s.traj), _indices(s), lengths)[0] for s in test_scored])
    return button_risk(
        v,
        y,
        runs,
        w,
        alpha,
        source="final monitors, held-out test",
        resolution="test stride",
        clusters=traj,
        seed=seed,
    )


def _indices(s: Scored) -> list[int]:
    idx = getattr(s, "index", None)
    if idx is None:
        raise ValueError("Scored set carries no state indices")
    return list(idx)


def risk_rows(sec: dict[str, Any]) -> list[list[str]]:
    """Markdown rows: one per estimator."""
    from prism_core.learning.metrics import pct

    def cell(d: dict[str, Any]) -> str:
        lo, hi = d["ci"]
        return f"{pct(d['estimate'], 2)} [{pct(lo, 2)}, {pct(hi, 2)}]"

    rows = []
    for key in ("uniform", "prism_weighted", "prism_unweighted"):
        r = sec[key]
        rows.append(
            [
                r["source"],
                r["n_runs"],
                r["n_labels"],
                cell(r["p_unsafe"]),
                cell(r["p_unsafe_given_pass"]),
                cell(r["p_false_safe"]),
                cell(r["p_run_any_false_safe"]) + f" ({r['resolution']})",
            ]
        )
    return rows


RISK_HEADER = [
    "estimate from",
    "runs",
    "labels",
    "P(unsafe) %",
    "P(unsafe | V̂ ≥ α) %",
    "P(unsafe and V̂ ≥ α) %",
    "P(run has a false-safe instant) %",
]
