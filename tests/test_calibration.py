"""Certified α: exact binomial arithmetic, coverage over many draws, and fresh block_brake data."""

import math

import numpy as np
import pytest

from prism_core.calibration import binom_cdf, calibrate, clopper_pearson_upper, min_unsafe_for
from prism_core.errors import InputError
from prism_core.labeling import label_states
from prism_core.metrics import evaluate
from prism_core.monitor import MonitorConfig, train_monitor
from prism_core.randomization import DRDraw, DRRanges
from prism_core.scenarios import get_scenario


def test_binomial_cdf_and_clopper_pearson():
    assert binom_cdf(0, 10, 0.1) == pytest.approx(0.9**10)
    assert binom_cdf(1, 3, 0.5) == pytest.approx(0.5)
    assert binom_cdf(10, 10, 0.3) == 1.0 and binom_cdf(-1, 10, 0.3) == 0.0
    # zero successes: the bound solves (1 - p)^n = δ
    assert clopper_pearson_upper(0, 50, 0.05) == pytest.approx(1 - 0.05 ** (1 / 50), rel=1e-9)
    assert clopper_pearson_upper(5, 50, 0.05) > 5 / 50
    assert min_unsafe_for(0.1, 0.05) == 29  # 0.9^29 < 0.05 < 0.9^28


def test_guarantee_holds_over_repeated_calibration_draws():
    # unsafe scores ~ U(0, 1): the true false-safe rate of threshold α is exactly 1 - α
    eps, delta, n = 0.1, 0.1, 200
    rng = np.random.default_rng(0)
    violations, rates = 0, []
    for _ in range(2000):
        v = np.concatenate([rng.random(n), rng.random(300) ** 0.2])
        y = np.concatenate([np.zeros(n, bool), np.ones(300, bool)])
        cal = calibrate(v, y, eps, delta)
        true_rate = 1 - cal.alpha
        rates.append(true_rate)
        violations += true_rate > eps
        assert cal.false_safe_bound <= eps + 1e-12
    # P(violation) = P(Bin(200, ε) <= 14) = 0.093 <= δ; 2000 draws: binomial spread ±0.0065
    assert violations / 2000 <= delta + 0.02
    # and it is not trivially conservative: the typical rate sits close to ε
    assert 0.6 * eps < np.median(rates) < eps


def test_too_few_unsafe_states_is_a_named_error():
    v, y = np.array([0.2, 0.9]), np.array([False, True])
    with pytest.raises(InputError, match="needs at least 29"):
        calibrate(v, y, 0.1, 0.05)
    with pytest.raises(InputError, match="epsilon"):
        calibrate(v, y, 0.0, 0.05)


def _labeled(sc, seeds, stride):
    trajs = [sc.nominal(s) for s in seeds]
    phys = np.concatenate([t.physics[::stride] for t in trajs])
    ctrl = np.concatenate([t.controller[::stride] for t in trajs])
    draws = [DRDraw.draw(DRRanges(), 7_000_000 + i) for i in range(len(phys))]
    labels = label_states(sc, phys, ctrl, draws, nthread=1)
    return sc.features(phys, ctrl), np.array([lab.safe for lab in labels])


def test_calibrated_alpha_keeps_false_safe_under_epsilon_on_fresh_block_brake_data():
    sc = get_scenario("block_brake")
    x_tr, y_tr = _labeled(sc, range(200, 215), 3)
    mon = train_monitor(
        x_tr,
        y_tr,
        feature_names=sc.feature_names(),
        scenario=sc.name,
        scenario_version=sc.version,
        config=MonitorConfig(seed=0, max_epochs=100),
    )
    x_cal, y_cal = _labeled(sc, range(300, 360), 1)
    x_new, y_new = _labeled(sc, range(400, 480), 1)
    eps, delta = 0.05, 0.05
    cal = calibrate(mon.predict(x_cal), y_cal, eps, delta)
    fresh = evaluate(mon.predict(x_new), y_new, cal.alpha)
    at_half = evaluate(mon.predict(x_new), y_new, 0.5)
    print(
        f"\nα={cal.alpha:.4f} n_unsafe_cal={cal.n_unsafe} bound={cal.false_safe_bound:.4f} "
        f"cal safe acc={cal.safe_acc:.3f}; fresh: false-safe={fresh.false_safe_rate:.4f} "
        f"(n_unsafe={fresh.n_unsafe}) safe acc={fresh.safe_acc:.3f}; at α=0.5 false-safe="
        f"{at_half.false_safe_rate:.4f}"
    )
    assert cal.n_unsafe >= min_unsafe_for(eps, delta)
    assert cal.false_safe_bound <= eps
    assert fresh.n_unsafe >= 100 and fresh.false_safe_rate <= eps
    assert not math.isnan(fresh.safe_acc) and fresh.safe_acc > 0.5  # certified, and still useful
