"""The per-sample loss and class weights of eq. (4), in numpy: the sampler and the metrics use them
without importing torch (a labeling worker never loads the learning library)."""

from __future__ import annotations

import numpy as np


def class_weights(y: np.ndarray) -> np.ndarray:
    """ω(y) of eq. (4): n / (2 n_class), so each present class has total weight n/2."""
    y = np.asarray(y, dtype=bool)
    n, n_safe = y.size, int(y.sum())
    n_unsafe = n - n_safe
    w_safe = n / (2 * n_safe) if n_safe else 0.0
    w_unsafe = n / (2 * n_unsafe) if n_unsafe else 0.0
    return np.where(y, w_safe, w_unsafe).astype(np.float64)


def smoothed_targets(y: np.ndarray, epsilon: float) -> np.ndarray:
    """Training targets y (1 − ε) + ε / 2 (label smoothing): safe -> 1 − ε/2, unsafe -> ε/2.

    ε = 0 returns the hard labels as 0.0 / 1.0 exactly."""
    t = np.asarray(y, dtype=np.float64)
    return t if epsilon == 0.0 else t * (1.0 - epsilon) + 0.5 * epsilon


def bce(v_hat: np.ndarray, y: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """Per-sample binary cross-entropy ℓ(V̂, y), y = 1 for safe: the residual of Alg. 1."""
    p = np.clip(np.asarray(v_hat, dtype=np.float64), eps, 1 - eps)
    y = np.asarray(y, dtype=np.float64)
    loss: np.ndarray = -(y * np.log(p) + (1 - y) * np.log(1 - p))
    return loss


def outcome_targets(
    frac_safe: np.ndarray, counts: np.ndarray | None = None, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(target, weight) per state of eq. (4) generalised to k safe of n rollouts (``frac_safe`` =
    k / n, ``counts`` = n) with optional design weights (p_nom / q).

    The binomial likelihood of k of n is the sum of the n per-rollout BCE terms, i.e. n times the
    BCE with the soft target k / n: so a state's safe mass is a = w·n·k/n and its unsafe mass
    b = w·n·(1 − k/n), and each class's total is scaled to half the total mass (ω of eq. (4)).
    Returned per state: target a' / (a' + b') and weight a' + b' (a', b' after the class scaling).
    With hard labels, one rollout each and no design weights this is exactly (y, ``class_weights``).
    """
    y = np.asarray(frac_safe, dtype=np.float64)
    n = np.ones_like(y) if counts is None else np.asarray(counts, dtype=np.float64)
    w = np.ones_like(y) if weights is None else np.asarray(weights, dtype=np.float64)
    a, b = w * n * y, w * n * (1.0 - y)
    total_a, total_b = float(a.sum()), float(b.sum())
    total = total_a + total_b
    w_safe = total / (2 * total_a) if total_a > 0 else 0.0
    w_unsafe = total / (2 * total_b) if total_b > 0 else 0.0
    mass = w_safe * a + w_unsafe * b
    with np.errstate(invalid="ignore", divide="ignore"):
        target = np.where(mass > 0, w_safe * a / np.where(mass > 0, mass, 1.0), y)
    return target, mass
