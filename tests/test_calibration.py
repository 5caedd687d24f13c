"""Certified α: exact binomial arithmetic, coverage over many draws (independent states, and
trajectories whose states are correlated by construction), and fresh block_brake data."""

import math

import numpy as np
import pytest

from prism_core.engine.labeling import label_states
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.errors import InputError
from prism_core.learning.calibration import (
    binom_cdf,
    calibrate,
    clopper_pearson_upper,
    hb_pvalue,
    hb_upper,
    min_unsafe_for,
)
from prism_core.learning.metrics import evaluate
from prism_core.learning.monitor import MonitorConfig, train_monitor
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


# -- correlated trajectories: a state's score = its trajectory's latent level + small noise --------
SIGMA, M, N_TRAJ = 0.3, 30, 60  # within-trajectory correlation 1 / (1 + σ²) = 0.92
_GRID = np.linspace(-7, 7, 1401)
_GRID_W = np.exp(-(_GRID**2) / 2) / np.exp(-(_GRID**2) / 2).sum()
_erf = np.vectorize(math.erf)


def _phi(x):
    return 0.5 * (1 + _erf(np.asarray(x, dtype=float) / math.sqrt(2)))


def _correlated_draw(rng, n_traj=N_TRAJ):
    """Unsafe scores u_i + σ z_ij (u_i, z_ij ~ N(0, 1)), plus safe states scored higher."""
    u = rng.standard_normal(n_traj)
    unsafe = u[:, None] + SIGMA * rng.standard_normal((n_traj, M))
    safe = 2.5 + rng.standard_normal((n_traj, 10))
    v = np.concatenate([unsafe.ravel(), safe.ravel()])
    y = np.concatenate([np.zeros(unsafe.size, bool), np.ones(safe.size, bool)])
    groups = np.concatenate([np.repeat(np.arange(n_traj), M), np.repeat(np.arange(n_traj), 10)])
    return v, y, groups


def _true_rate(alpha):
    """P(unsafe state scored >= α) = E[per-trajectory false-safe fraction] (M fixed): exact."""
    return 1 - float(_phi(alpha / math.sqrt(1 + SIGMA**2)))


def _true_any(alpha):
    """P(some unsafe state of a trajectory scored >= α) = 1 - E_u[Φ((α - u)/σ)^M], by quadrature."""
    return 1 - float(np.sum(_GRID_W * _phi((alpha - _GRID) / SIGMA) ** M))


def test_state_bound_fails_under_correlation_while_trajectory_bounds_hold():
    eps, delta, draws = 0.1, 0.1, 300
    rng = np.random.default_rng(1)
    viol = {"state": 0, "mean": 0, "any": 0}
    rates: dict[str, list[float]] = {k: [] for k in viol}
    k_any = None
    for _ in range(draws):
        v, y, g = _correlated_draw(rng)
        st = calibrate(v, y, eps, delta, unit="state")
        mean = calibrate(v, y, eps, delta, groups=g)  # the default with trajectory keys
        any_ = calibrate(v, y, eps, delta, groups=g, guarantee="any")
        assert (mean.unit, mean.guarantee, any_.guarantee) == ("trajectory", "mean", "any")
        assert mean.n_units == any_.n_units == N_TRAJ and st.n_units == N_TRAJ * M
        assert mean.false_safe_bound <= eps + 1e-9 and any_.false_safe_bound <= eps + 1e-9
        k_any = any_.allowed_false_safe
        for name, cal, truth in (
            ("state", st, _true_rate),
            ("mean", mean, _true_rate),
            ("any", any_, _true_any),
        ):
            r = truth(cal.alpha)
            rates[name].append(r)
            viol[name] += r > eps
    freq = {k: n / draws for k, n in viol.items()}
    med = {k: float(np.median(r)) for k, r in rates.items()}
    print(f"\nviolation frequency over {draws} draws (δ = {delta}): {freq}; median true rate {med}")
    # 1800 correlated states are ~60 independent samples: the state bound is far too optimistic
    assert freq["state"] >= 3 * delta
    # exact binomial over trajectories: P(violation) <= P(Bin(60, ε) <= k*) <= δ; 300 draws: sd ~0.017
    assert k_any is not None and freq["any"] <= binom_cdf(k_any, N_TRAJ, eps) + 0.02
    assert freq["mean"] <= delta
    # and neither trajectory bound is vacuous: α is well below "reject every unsafe score seen"
    assert med["any"] > 0.3 * eps and med["mean"] > 0.15 * eps


def test_trajectory_bound_on_independent_states_matches_the_state_bound_in_spirit():
    # with one unsafe state per trajectory the two units see the same samples: same α for "any"
    rng = np.random.default_rng(5)
    v = np.concatenate([rng.random(100), 1 + rng.random(50)])
    y = np.concatenate([np.zeros(100, bool), np.ones(50, bool)])
    g = np.concatenate([np.arange(100), rng.integers(0, 100, 50)])
    st = calibrate(v, y, 0.1, 0.1, unit="state")
    an = calibrate(v, y, 0.1, 0.1, groups=g, guarantee="any")
    assert an.alpha == st.alpha and an.allowed_false_safe == st.allowed_false_safe
    mean = calibrate(v, y, 0.1, 0.1, groups=g)
    assert mean.alpha >= st.alpha  # Hoeffding-Bentkus is looser than the exact binomial


def test_hoeffding_bentkus_pvalue_and_upper_bound():
    assert hb_pvalue(0.0, 59, 0.05) == pytest.approx(0.95**59)  # at R̂ = 0: (1 - ε)^n
    assert hb_pvalue(0.05, 100, 0.05) == 1.0 and hb_pvalue(0.2, 100, 0.05) == 1.0
    assert hb_pvalue(0.01, 200, 0.05) < hb_pvalue(0.02, 200, 0.05) < hb_pvalue(0.03, 200, 0.05)
    ub = hb_upper(0.02, 200, 0.05)
    assert 0.02 < ub < 0.1 and hb_pvalue(0.02, 200, ub) <= 0.05 + 1e-9


def test_too_few_trajectories_is_a_named_error():
    rng = np.random.default_rng(2)
    v, y, g = _correlated_draw(rng, n_traj=6)  # g1_conveyor's calibration set: 6 trajectories
    with pytest.raises(InputError, match=r"6 trajectories with unsafe states \(of 6\).*at least 59"):
        calibrate(v, y, 0.05, 0.05, groups=g)
    with pytest.raises(InputError, match="trajectory key"):
        calibrate(v, y, 0.05, 0.05, unit="trajectory")
    with pytest.raises(InputError, match="one trajectory key per state"):
        calibrate(v, y, 0.05, 0.05, groups=g[:-1])
    with pytest.raises(InputError, match="guarantee"):
        calibrate(v, y, 0.05, 0.05, groups=g, guarantee="all")  # type: ignore[arg-type]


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
    groups = np.concatenate([np.full(len(t.physics[::stride]), s) for s, t in zip(seeds, trajs, strict=True)])
    return sc.features(phys, ctrl), np.array([lab.safe for lab in labels]), groups


def _per_trajectory(v, y, groups, alpha):
    """(mean false-safe fraction, share with a false-safe state) over trajectories with unsafe states."""
    fs = (v >= alpha) & ~y
    trajs = np.unique(groups[~y])
    frac = [fs[groups == t].sum() / (~y & (groups == t)).sum() for t in trajs]
    return float(np.mean(frac)), float(np.mean([fs[groups == t].any() for t in trajs]))


@pytest.mark.slow  # labels and trains on fresh block_brake seeds: ~23 s
def test_calibrated_alpha_keeps_false_safe_under_epsilon_on_fresh_block_brake_data():
    sc = get_scenario("block_brake")
    x_tr, y_tr, _ = _labeled(sc, range(200, 215), 3)
    mon = train_monitor(
        x_tr,
        y_tr,
        feature_names=sc.feature_names(),
        scenario=sc.name,
        scenario_version=sc.version,
        config=MonitorConfig(seed=0, max_epochs=100),
    )
    x_cal, y_cal, g_cal = _labeled(sc, range(300, 360), 1)
    x_new, y_new, g_new = _labeled(sc, range(400, 480), 1)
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
    # trajectory unit: only 19 of the 60 calibration trajectories have unsafe states — too few for
    # ε = δ = 0.05 (needs 59), enough for ε = δ = 0.2 (needs 8)
    v_cal, v_new = mon.predict(x_cal), mon.predict(x_new)
    with pytest.raises(InputError, match="needs at least 59"):
        calibrate(v_cal, y_cal, eps, delta, groups=g_cal)
    for guarantee in ("mean", "any"):
        tc = calibrate(v_cal, y_cal, 0.2, 0.2, groups=g_cal, guarantee=guarantee)
        mean_frac, any_share = _per_trajectory(v_new, y_new, g_new, tc.alpha)
        print(
            f"trajectory/{guarantee}: α={tc.alpha:.4f} n={tc.n_units} bound={tc.false_safe_bound:.4f} "
            f"cal safe acc={tc.safe_acc:.3f}; fresh: mean fraction={mean_frac:.4f} any={any_share:.4f}"
        )
        assert tc.n_units == 19 and tc.false_safe_bound <= 0.2
        assert (mean_frac if guarantee == "mean" else any_share) <= 0.2
