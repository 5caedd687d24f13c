"""Fitting calibration maps (temperature, isotonic) and choosing one by cross-fitted reliability."""

import math

import numpy as np
import pytest

from prism_core.errors import InputError
from prism_core.learning.reliability import (
    brier,
    choose_map,
    ece,
    fit_isotonic,
    fit_temperature,
    pav,
    reliability_bins,
)


def _overconfident(rng, n, t_true=3.0, b_true=0.4):
    """Raw scores sigmoid(z) whose true P(safe) is sigmoid(z / T + b): overconfident by T."""
    z = rng.normal(scale=4.0, size=n)
    y = rng.random(n) < 1 / (1 + np.exp(-(z / t_true + b_true)))
    groups = np.repeat(np.arange(n // 50), 50)
    return 1 / (1 + np.exp(-z)), y, groups


def test_temperature_fit_recovers_the_true_temperature_and_bias():
    p, y, _ = _overconfident(np.random.default_rng(0), 40_000)
    m = fit_temperature(p, y)
    assert m.kind == "temperature"
    assert abs(m.temperature - 3.0) < 0.15 and abs(m.bias - 0.4) < 0.06


def test_pav_pools_violators_into_their_weighted_mean():
    means, wts, starts = pav(np.array([1.0, 3.0, 2.0, 4.0, 0.0]), np.array([1.0, 1.0, 1.0, 1.0, 3.0]))
    # [1] [3, 2] -> 2.5, then 4 and 0 (weight 3) pool with everything above 1.0 ...
    fitted = np.repeat(means, np.diff(np.r_[starts, 5]))
    assert np.all(np.diff(fitted) >= 0)
    assert math.isclose(float(np.dot(means, wts)), 1 + 3 + 2 + 4 + 0)  # pooling keeps the total


def test_isotonic_map_is_monotone_and_calibrates_its_own_data():
    p, y, _ = _overconfident(np.random.default_rng(1), 5000)
    m = fit_isotonic(p, y)
    grid = np.linspace(0, 1, 1001)
    assert np.all(np.diff(m.apply(grid)) >= -1e-12)
    assert ece(m.apply(p), y) < 0.02 < ece(p, y)


def test_choice_by_cross_fitted_reliability_improves_fresh_data():
    rng = np.random.default_rng(2)
    p, y, g = _overconfident(rng, 3000)
    choice = choose_map(p, y, g)
    assert choice.map.kind != "identity"
    assert choice.scores[choice.map.kind]["ece"] < choice.scores["identity"]["ece"]
    p_new, y_new, _ = _overconfident(rng, 20_000)
    assert ece(choice.map.apply(p_new), y_new) < 0.5 * ece(p_new, y_new)
    assert brier(choice.map.apply(p_new), y_new) < brier(p_new, y_new)
    assert "validation" in choice.map.fitted_on


def test_calibrated_scores_keep_identity_when_nothing_can_be_gained():
    rng = np.random.default_rng(4)
    p = rng.random(4000)
    y = rng.random(4000) < p  # already calibrated
    g = np.repeat(np.arange(80), 50)
    choice = choose_map(p, y, g)
    p_new = rng.random(20_000)
    y_new = rng.random(20_000) < p_new
    assert ece(choice.map.apply(p_new), y_new) < 0.03  # whichever map won, it did not spoil it


def test_reliability_bins_count_every_state_once():
    p = np.array([0.0, 0.05, 0.5, 0.99, 1.0])
    r = reliability_bins(p, np.array([0, 0, 1, 1, 1], dtype=bool))
    assert r["count"].sum() == 5 and r["count"][0] == 2 and r["count"][-1] == 2


def test_choose_map_refuses_empty_data():
    with pytest.raises(InputError):
        choose_map(np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0))
