"""The risk at the button: what a user pressing the E-stop at a random instant of a nominal run faces.

Nominal trigger distribution p_nom: a nominal run drawn at random (runs are i.i.d. seeds), then an
instant uniformly in it. For a monitor that lets the stop through when V̂ ≥ α:

- ``p_unsafe_given_pass`` = P(unsafe | V̂ ≥ α): of the stops the monitor calls safe, the share
  that end in a failure (what "the light is green" is worth);
- ``p_false_safe`` = P(unsafe and V̂ ≥ α): the share of all instants at which the monitor is
  dangerously wrong;
- ``p_run_any_false_safe`` = P(a run holds at least one false-safe instant), at the labeling
  resolution (a finer stride can only find more, so it is a lower bound on the continuous one).

**Weights.** Every label stands for the stretch of its trajectory nearest to it (its Voronoi cell
in time): a state labeled on a uniform stride-s grid stands for s instants; one inside a PRISM fine
window (stride f) for f. The label's *proposal density* q — how densely the sampler labeled around
it, in labels per instant — is 1 / cell, and its importance weight is p_nom / q = cell / n_states
(n_states: its trajectory's length), so every trajectory carries total weight 1 under either
sampler. Estimates are self-normalized (weighted sums divided by the total weight of the event
conditioned on), with trajectory-clustered bootstrap intervals: runs are the independent unit.
On a uniform grid this is the plain per-run average; on PRISM's coarse + fine labels it undoes the
over-sampling of the boundary, which an unweighted average over PRISM's labels would count many
times over.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from prism_core.errors import InputError
from prism_core.intervals import wilson
from prism_core.learning.stats import N_BOOT, Interval, clustered_proportion, clustered_ratio

K = TypeVar("K", bound=Hashable)  # a trajectory's key, whatever its type


def voronoi_cells(indices: Sequence[int] | np.ndarray, n_states: int) -> np.ndarray:
    """Length (in instants) of the stretch of [0, n_states) nearest to each labeled state.

    ``indices`` may repeat (a state labeled under several DR seeds): repeats share their cell.
    Returns one cell length per entry of ``indices``, in its order; they sum to n_states.
    """
    idx = np.asarray(indices, dtype=np.int64)
    if idx.size == 0:
        return np.zeros(0)
    if n_states < 1 or idx.min() < 0 or idx.max() >= n_states:
        raise InputError(f"state indices must lie in [0, {n_states}), got {idx.min()}..{idx.max()}")
    uniq, inv, cnt = np.unique(idx, return_inverse=True, return_counts=True)
    mid = (uniq[1:] + uniq[:-1]) / 2.0  # boundaries half-way between neighbouring labeled states
    lo = np.r_[-0.5, mid]
    hi = np.r_[mid, n_states - 0.5]
    lengths: np.ndarray = ((hi - lo) / cnt)[inv]
    return lengths


def design_weights(
    trajectories: Sequence[K], indices: Sequence[int], n_states: Mapping[K, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(importance weight p_nom / q, proposal density q) of every label.

    ``trajectories[i]``, ``indices[i]``: where label i was taken; ``n_states``: each trajectory's
    length. Weights sum to 1 per trajectory.
    """
    traj = np.asarray(trajectories, dtype=object)
    idx = np.asarray(indices, dtype=np.int64)
    if traj.shape != idx.shape:
        raise InputError("need one trajectory key per state index")
    w = np.zeros(idx.size)
    q = np.zeros(idx.size)
    for key in dict.fromkeys(traj.tolist()):
        sel = np.flatnonzero(traj == key)
        n = int(n_states[key])
        cell = voronoi_cells(idx[sel], n)
        w[sel] = cell / n
        q[sel] = 1.0 / cell
    return w, q


@dataclass(frozen=True)
class ButtonRisk:
    """The risk at the button for one monitor (or a pool of monitors) on one set of labels."""

    alpha: float
    source: str  # "uniform held-out" or "PRISM importance-sampled"
    n_labels: int
    n_runs: int
    p_unsafe_given_pass: Interval
    p_false_safe: Interval
    p_unsafe: Interval
    p_run_any_false_safe: Interval
    resolution: str  # how densely the runs were labeled (the "any" figure depends on it)

    def to_dict(self) -> dict[str, Any]:
        return {
            "alpha": self.alpha,
            "source": self.source,
            "n_labels": self.n_labels,
            "n_runs": self.n_runs,
            "p_unsafe_given_pass": self.p_unsafe_given_pass.to_dict(),
            "p_false_safe": self.p_false_safe.to_dict(),
            "p_unsafe": self.p_unsafe.to_dict(),
            "p_run_any_false_safe": self.p_run_any_false_safe.to_dict(),
            "resolution": self.resolution,
        }


def button_risk(
    v_hat: np.ndarray,
    y: np.ndarray,
    runs: np.ndarray | Sequence[Any],
    weights: np.ndarray,
    alpha: float,
    *,
    source: str,
    resolution: str = "",
    clusters: np.ndarray | Sequence[Any] | None = None,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> ButtonRisk:
    """Self-normalized estimates of the risk at the button, intervals clustered by trajectory.

    ``runs``: each label's run (one monitor on one trajectory); ``weights``: p_nom / q per label
    (see ``design_weights``), each run's summing to the same total. ``clusters``: the independent
    unit of each label (default: its run). Several monitors judged on one shared test trajectory
    are several runs but one cluster: the bootstrap must resample the trajectory.
    """
    v = np.asarray(v_hat, dtype=np.float64)
    safe = np.asarray(y, dtype=bool)
    w = np.asarray(weights, dtype=np.float64)
    g = np.asarray(runs, dtype=object)
    c = g if clusters is None else np.asarray(clusters, dtype=object)
    if not (v.shape == safe.shape == w.shape == g.shape == c.shape) or v.ndim != 1:
        raise InputError("scores, labels, runs, clusters and weights must be equal-length 1-D arrays")
    if np.any(w < 0) or not np.isfinite(w).all():
        raise InputError("importance weights must be finite and >= 0")
    passed = v >= alpha
    fs = passed & ~safe
    kw = {"n_boot": n_boot, "seed": seed}
    given = clustered_ratio(w * fs, w * passed, c, **kw)
    joint = clustered_ratio(w * fs, w, c, **kw)
    unsafe = clustered_ratio(w * ~safe, w, c, **kw)
    keys, first = np.unique(g, return_index=True)
    any_fs = np.array([bool(fs[g == k].any()) for k in keys])
    if clusters is None:  # runs are independent: Wilson over runs is valid
        lo, hi = wilson(int(any_fs.sum()), keys.size)
        run_any = Interval(float(any_fs.mean()) if keys.size else math.nan, lo, hi)
    else:
        run_any = clustered_proportion(any_fs, c[first], **kw)
    return ButtonRisk(
        alpha=float(alpha),
        source=source,
        n_labels=int(v.size),
        n_runs=len(keys),
        p_unsafe_given_pass=given,
        p_false_safe=joint,
        p_unsafe=unsafe,
        p_run_any_false_safe=run_any,
        resolution=resolution,
    )


def intervals_overlap(a: Interval, b: Interval) -> bool:
    """Whether two intervals share a point (the agreement check of two estimators)."""
    return bool(a.lo <= b.hi and b.lo <= a.hi)
