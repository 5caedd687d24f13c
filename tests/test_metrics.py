"""Metrics: hand-checkable confusion counts, AUROC, Wilson intervals, α sweeps."""

import math

import numpy as np
import pytest

from prism_core.errors import InputError
from prism_core.learning.metrics import alpha_sweep, auroc, evaluate, wilson


def test_counts_on_a_hand_built_example():
    y = np.array([True, True, True, False, False])
    v = np.array([0.9, 0.6, 0.2, 0.4, 0.7])
    m = evaluate(v, y, alpha=0.5)
    assert (m.n, m.n_safe, m.n_unsafe) == (5, 3, 2)
    assert m.safe_acc == pytest.approx(2 / 3)
    assert m.unsafe_acc == pytest.approx(1 / 2)
    assert m.false_safe_rate == pytest.approx(1 / 2)
    assert m.unsafe_ratio == pytest.approx(2 / 5)
    assert m.accuracy == pytest.approx(3 / 5)
    # pairs (safe, unsafe): 0.9>0.4,0.9>0.7,0.6>0.4,0.6<0.7,0.2<0.4,0.2<0.7 -> 3/6
    assert m.auroc == pytest.approx(0.5)


def test_auroc_perfect_inverted_and_ties():
    y = np.array([False, False, True, True])
    assert auroc(np.array([0.1, 0.2, 0.8, 0.9]), y) == 1.0
    assert auroc(np.array([0.9, 0.8, 0.2, 0.1]), y) == 0.0
    assert auroc(np.full(4, 0.5), y) == 0.5
    assert math.isnan(auroc(np.array([0.1, 0.2]), np.array([True, True])))


def test_wilson_contains_the_proportion_and_narrows_with_n():
    lo, hi = wilson(30, 100)
    assert lo < 0.3 < hi
    lo2, hi2 = wilson(300, 1000)
    assert hi2 - lo2 < hi - lo
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    # known value: 95% Wilson interval of 5/10 is about (0.2366, 0.7634)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-3)


def test_alpha_sweep_trades_safe_for_unsafe_accuracy():
    rng = np.random.default_rng(0)
    y = rng.random(500) < 0.7
    v = np.clip(np.where(y, 0.65, 0.35) + rng.normal(0, 0.15, 500), 0, 1)
    sweep = alpha_sweep(v, y, [0.3, 0.5, 0.7])
    safe = [m.safe_acc for m in sweep]
    unsafe = [m.unsafe_acc for m in sweep]
    assert safe == sorted(safe, reverse=True) and unsafe == sorted(unsafe)
    assert safe[0] > safe[-1] and unsafe[-1] > unsafe[0]


def test_shape_mismatch_is_an_input_error():
    with pytest.raises(InputError, match="equal-length"):
        evaluate(np.zeros(3), np.zeros(4, dtype=bool))
