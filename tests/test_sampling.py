"""Sampling rules: strides, the conformal quantile, fine windows and the β budget."""

import numpy as np
import pytest

from prism_core.errors import InputError
from prism_core.learning.sampling import (
    WindowRule,
    class_balanced,
    conformal_quantile,
    label_free_scores,
    loss_triggers,
    uniform_indices,
    window_candidates,
)


def test_uniform_indices():
    assert uniform_indices(10, 3).tolist() == [0, 3, 6, 9]
    assert uniform_indices(10, 3, offset=1).tolist() == [1, 4, 7]
    assert uniform_indices(0, 3).size == 0
    with pytest.raises(InputError, match="stride"):
        uniform_indices(10, 0)


def test_conformal_quantile_is_the_finite_sample_order_statistic():
    v = np.arange(1, 11, dtype=float)  # 1..10
    # ceil(11 * 0.8) = 9th smallest
    assert conformal_quantile(v, 0.2) == 9.0
    # ceil(11 * 0.95) = 11 > n: capped at the maximum
    assert conformal_quantile(v, 0.05) == 10.0
    assert conformal_quantile(np.array([]), 0.1) == np.inf
    with pytest.raises(InputError, match="delta"):
        conformal_quantile(v, 0.0)


def test_triggers_are_coarse_states_reaching_the_quantile():
    idx, score = loss_triggers(np.array([0, 10, 20, 30]), np.array([0.1, 2.0, 0.5, 3.0]), q=0.5)
    assert idx.tolist() == [10, 20, 30] and score.tolist() == [2.0, 0.5, 3.0]


def test_windows_cover_fine_grid_around_triggers_minus_coarse_states():
    rule = WindowRule(coarse_stride=10, fine_stride=2, window=4, beta=0.9)  # budget large
    coarse = uniform_indices(50, 10)
    fine = window_candidates(50, np.array([20]), np.array([1.0]), rule, coarse)
    assert fine.tolist() == [16, 18, 22, 24]
    # clipped at the trajectory ends
    fine = window_candidates(50, np.array([0, 40]), np.array([1.0, 1.0]), rule, coarse)
    assert fine.tolist() == [2, 4, 36, 38, 42, 44]


def test_budget_keeps_the_highest_loss_trigger_and_nearest_states_first():
    coarse = uniform_indices(100, 10)  # 10 coarse states
    rule = WindowRule(coarse_stride=10, fine_stride=1, window=5, beta=0.2)  # budget round(0.25*10) = 2
    assert rule.fine_budget(len(coarse)) == 2
    fine = window_candidates(100, np.array([30, 70]), np.array([0.5, 2.0]), rule, coarse)
    assert fine.tolist() == [69, 71]
    # β = 0: no fine states at all
    none = window_candidates(100, np.array([30]), np.array([1.0]), WindowRule(10, 1, 5, 0.0), coarse)
    assert none.size == 0


def test_window_rule_validation():
    with pytest.raises(InputError, match="fine stride"):
        WindowRule(coarse_stride=2, fine_stride=5, window=3, beta=0.5)
    with pytest.raises(InputError, match="beta"):
        WindowRule(coarse_stride=5, fine_stride=1, window=3, beta=1.0)


def test_label_free_scores():
    v = np.array([0.1, 0.49, 0.9])
    assert np.argmax(label_free_scores(v, np.zeros(3), "margin", 0.5)) == 1
    assert label_free_scores(v, np.array([0.0, 0.1, 0.3]), "ensemble", 0.5).tolist() == [0.0, 0.1, 0.3]
    with pytest.raises(InputError, match="label-free"):
        label_free_scores(v, v, "loss", 0.5)


def test_class_balanced_subset():
    y = np.array([True] * 20 + [False] * 5)
    pick = class_balanced(y, seed=0)
    assert pick.size == 10 and y[pick].sum() == 5
    assert np.array_equal(pick, class_balanced(y, seed=0))
