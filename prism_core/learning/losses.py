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
