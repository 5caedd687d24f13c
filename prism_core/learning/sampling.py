"""Which states of a trajectory to label: uniform strides and PRISM's importance windows (Alg. 1).

The paper samples from p_mix = (1 − β) p_nom + β p_imp, where p_imp is p_nom restricted to the
importance region T = {x : ℓ(V̂(x), y(x)) ≥ q_{1−δ}} and q_{1−δ} is the (1 − δ) quantile of the
current monitor's residuals on a fixed validation set. It realises this by a coarse stride
everywhere and a fine stride where a trajectory enters T. Membership of T needs a label, so the
exact rule here is, for each new trajectory of n states and the monitor V̂_k of iteration k:

1. **Residual threshold.** r = per-label BCE ℓ(V̂_k(x), y) over every validation label;
   q = the ⌈(n_val + 1)(1 − δ)⌉-th smallest r (the finite-sample conformal quantile, capped at the
   largest residual).
2. **Coarse pass** (the (1 − β) part): label states 0, c, 2c, ... (c = ``coarse_stride``).
3. **Triggers.** A coarse state with ℓ(V̂_k(x), y) ≥ q lies in T; it is a trigger.
4. **Fine windows** (the β part): around each trigger i, the states i + j·f for integer j with
   |j·f| ≤ w (f = ``fine_stride``, w = ``window``, both in states), clipped to [0, n), minus
   states already chosen.
5. **Budget β.** The fine labels of a trajectory are at most B_f = round(β / (1 − β) · n_coarse),
   so at most a fraction β of its new labels are fine ones. When the windows hold more candidates,
   the ones kept are those of the highest-loss trigger first, then nearest the trigger, then
   earliest (a total order: the choice is deterministic). Fewer candidates -> fewer labels: budget
   not needed near the boundary is not spent.

Label-free acquisition (``acquisition`` = "margin" or "ensemble") replaces steps 1-3 by scores that
need no label: every state on the trajectory's fine grid is scored — margin: s = −|V̂_k(x) − α|;
ensemble: s = std of the members' V̂ — and the triggers are the grid states scoring at least the
(1 − δ) conformal quantile of those scores, i.e. the trajectory's own most uncertain δ fraction
(without labels there is no residual to compare with the validation set, and a per-trajectory
quantile always spends the β budget). Steps 4-5 are the same, and coarse and fine states are
labeled in one pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from prism_core.errors import InputError

Acquisition = Literal["loss", "margin", "ensemble", "epistemic", "uniform"]
ACQUISITIONS: tuple[str, ...] = ("loss", "margin", "ensemble", "epistemic", "uniform")


def uniform_indices(n_states: int, stride: int, offset: int = 0) -> np.ndarray:
    """States offset, offset + stride, ... of a trajectory with n_states states."""
    if stride < 1:
        raise InputError(f"stride must be >= 1, got {stride}")
    if n_states < 1:
        return np.zeros(0, dtype=np.int64)
    return np.arange(offset % stride, n_states, stride, dtype=np.int64)


def conformal_quantile(values: np.ndarray, delta: float) -> float:
    """The ⌈(n + 1)(1 − δ)⌉-th smallest value (capped at the largest); +inf for no values."""
    if not 0.0 < delta < 1.0:
        raise InputError(f"delta must be in (0, 1), got {delta}")
    v = np.sort(np.asarray(values, dtype=np.float64))
    if v.size == 0:
        return math.inf
    k = min(v.size, math.ceil((v.size + 1) * (1.0 - delta)))
    return float(v[max(k, 1) - 1])


@dataclass(frozen=True)
class WindowRule:
    """Parameters of steps 2, 4 and 5 (all in states of the trajectory)."""

    coarse_stride: int
    fine_stride: int
    window: int
    beta: float

    def __post_init__(self) -> None:
        if self.coarse_stride < 1 or self.fine_stride < 1:
            raise InputError("coarse and fine strides must be >= 1")
        if self.fine_stride > self.coarse_stride:
            raise InputError(
                f"fine stride ({self.fine_stride}) must not exceed the coarse stride ({self.coarse_stride})"
            )
        if self.window < 0:
            raise InputError(f"window must be >= 0 states, got {self.window}")
        if not 0.0 <= self.beta < 1.0:
            raise InputError(f"beta must be in [0, 1), got {self.beta}")

    def fine_budget(self, n_coarse: int) -> int:
        return round(self.beta / (1.0 - self.beta) * n_coarse)


def window_candidates(
    n_states: int,
    triggers: np.ndarray,
    trigger_scores: np.ndarray,
    rule: WindowRule,
    exclude: np.ndarray,
    budget: int | None = None,
) -> np.ndarray:
    """Step 4 + 5: the fine states to label around triggers, budget-limited (by default the rule's
    β budget of the coarse states in ``exclude``), sorted."""
    taken = set(int(i) for i in exclude)
    best: dict[int, tuple[float, int]] = {}  # state -> (-score, distance) of its best trigger
    steps = rule.window // rule.fine_stride
    for trig, score in zip(np.asarray(triggers, dtype=np.int64), np.asarray(trigger_scores), strict=True):
        for j in range(-steps, steps + 1):
            s = int(trig) + j * rule.fine_stride
            if s < 0 or s >= n_states or s in taken:
                continue
            key = (-float(score), abs(j))
            if s not in best or key < best[s]:
                best[s] = key
    ranked = sorted(best, key=lambda s: (*best[s], s))
    if budget is None:
        budget = rule.fine_budget(len(exclude))
    return np.array(sorted(ranked[:budget]), dtype=np.int64)


def loss_triggers(coarse_idx: np.ndarray, coarse_loss: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: coarse states whose residual reaches the validation quantile."""
    hit = np.asarray(coarse_loss) >= q
    return np.asarray(coarse_idx)[hit], np.asarray(coarse_loss)[hit]


def label_free_scores(v_hat: np.ndarray, spread: np.ndarray, acquisition: str, alpha: float) -> np.ndarray:
    """Larger = more worth labeling, without a label: closeness to α, or ensemble spread."""
    if acquisition == "margin":
        return -np.abs(np.asarray(v_hat) - alpha)
    if acquisition == "ensemble":
        return np.asarray(spread, dtype=np.float64)
    raise InputError(f"acquisition '{acquisition}' is not label-free; choose one of margin, ensemble")


def class_balanced(y: np.ndarray, seed: int) -> np.ndarray:
    """Indices of a class-balanced subset: all of the rarer class, as many drawn from the other."""
    y = np.asarray(y, dtype=bool)
    rng = np.random.default_rng(seed)
    safe, unsafe = np.flatnonzero(y), np.flatnonzero(~y)
    k = min(safe.size, unsafe.size)
    pick = np.concatenate([rng.choice(safe, k, replace=False), rng.choice(unsafe, k, replace=False)])
    return np.sort(pick)


def entropy(p: np.ndarray) -> np.ndarray:
    """Binary entropy in nats, 0 at p = 0 or 1."""
    q = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1 - 1e-12)
    h: np.ndarray = -(q * np.log(q) + (1 - q) * np.log1p(-q))
    return h


def mutual_information(member_scores: np.ndarray) -> np.ndarray:
    """What one more outcome at a state would tell about the monitor (BALD): the entropy of the
    ensemble's mean minus the mean entropy of its members, for (members, N) scores.

    It is large where the members disagree (epistemic uncertainty) and ~0 where they agree, also
    where they agree on 0.5: a state whose stop is merely a coin flip is not worth a window.
    """
    m = np.asarray(member_scores, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] < 2:
        raise InputError(f"mutual information needs (members >= 2, N) scores, got shape {m.shape}")
    mi: np.ndarray = np.maximum(entropy(m.mean(axis=0)) - entropy(m).mean(axis=0), 0.0)
    return mi


@dataclass(frozen=True)
class Outcomes:
    """What is stored of one trajectory's labeled states: index, rollouts, safe ones, the monitor's
    V̂ there. Sorted by index, one entry per state."""

    index: np.ndarray
    n: np.ndarray
    safe: np.ndarray
    v_hat: np.ndarray


def disagreement(o: Outcomes, window: int) -> np.ndarray:
    """Per state, how strongly its outcomes disagree: +2 if its own rollouts disagree, +1 if the
    nearest labeled state on either side within ``window`` states has the other majority outcome,
    +1 if the monitor predicted the other outcome (|share safe − V̂| > 0.5)."""
    frac = o.safe / np.maximum(o.n, 1)
    own = (o.safe > 0) & (o.safe < o.n)
    major = frac >= 0.5
    near = np.zeros(o.index.size, dtype=bool)
    for side in (-1, 1):  # neighbour before / after along the trajectory
        j = np.arange(o.index.size) + side
        ok = (j >= 0) & (j < o.index.size)
        jj = np.clip(j, 0, max(o.index.size - 1, 0))
        close = ok & (np.abs(o.index[jj] - o.index) <= window)
        near |= close & (major[jj] != major)
    monitor = np.abs(frac - o.v_hat) > 0.5
    score: np.ndarray = 2 * own.astype(np.int64) + near.astype(np.int64) + monitor.astype(np.int64)
    return score


def plan_repeats(
    outcomes: list[Outcomes], window: int, base: int, cap: int, budget: int
) -> list[list[tuple[int, int]]]:
    """One round of adaptive repeats: per trajectory, (state index, target rollouts) pairs.

    A state repeated before whose own rollouts disagree is *followed*: doubled, up to ``cap``, so
    that a random stop ends with a V_stop estimate rather than a second coin flip. A state labeled
    ``base`` times is *opened* (doubled) if any of its outcomes disagree (``disagreement`` >= 1);
    consistent repeats mean a sharp boundary, not a coin flip, and end there. Follow-ups come
    first; openings are limited to a quarter of the budget's rollouts so that what is opened can be
    followed (a state with V_stop near 1/2 costs about four rollouts to reach eight). Within each,
    states go by disagreement, then by how close their share of safe outcomes is to 1/2, then in
    trajectory and index order (a total order: the choice is deterministic), until ``budget`` new
    rollouts are spent.
    """
    follow: list[tuple[int, float, int, int, int, int]] = []
    opening: list[tuple[int, float, int, int, int, int]] = []
    for t, o in enumerate(outcomes):
        score = disagreement(o, window)
        frac = o.safe / np.maximum(o.n, 1)
        for i in range(o.index.size):
            n = int(o.n[i])
            if n >= cap:
                continue
            entry = (-int(score[i]), abs(float(frac[i]) - 0.5), t, int(o.index[i]), n, min(cap, 2 * n))
            if n > base and 0 < int(o.safe[i]) < n:
                follow.append(entry)
            elif n <= base and score[i] >= 1:
                opening.append(entry)
    out: list[list[tuple[int, int]]] = [[] for _ in outcomes]
    left = budget
    opened, open_limit = 0, max(1, budget // 4)
    for group, limited in ((sorted(follow), False), (sorted(opening), True)):
        for _, _, t, idx, n, target in group:
            cost = target - n
            if cost > left or (limited and opened >= open_limit):
                continue
            out[t].append((idx, target))
            left -= cost
            opened += limited
    return out
