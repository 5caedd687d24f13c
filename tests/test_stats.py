"""The trajectory-clustered bootstrap on data with a known answer."""

import math

import numpy as np

from prism_core.learning.metrics import auroc, evaluate, wilson
from prism_core.learning.stats import (
    bootstrap_mean,
    bootstrap_statistic,
    clustered_auroc,
    clustered_proportion,
    weighted_auroc,
)

N_DATASETS = 300
N_TRAJ, N_STATES = 40, 60
A, B = 0.6, 1.4  # per-trajectory unsafe probability ~ Beta(A, B): strongly correlated states
TRUE_RATE = A / (A + B)


def _correlated(rng):
    """One data set: every state of a trajectory shares its trajectory's unsafe probability."""
    p = rng.beta(A, B, N_TRAJ)
    unsafe = rng.random((N_TRAJ, N_STATES)) < p[:, None]
    groups = np.repeat(np.arange(N_TRAJ), N_STATES)
    return unsafe.ravel(), groups


def test_clustered_bootstrap_covers_at_its_nominal_rate_where_wilson_does_not():
    rng = np.random.default_rng(7)
    hits_boot = hits_wilson = 0
    for i in range(N_DATASETS):
        unsafe, groups = _correlated(rng)
        ci = clustered_proportion(unsafe, groups, n_boot=1000, seed=i)
        hits_boot += ci.lo <= TRUE_RATE <= ci.hi
        lo, hi = wilson(int(unsafe.sum()), unsafe.size)
        hits_wilson += lo <= TRUE_RATE <= hi
    cover_boot, cover_wilson = hits_boot / N_DATASETS, hits_wilson / N_DATASETS
    # 95 % nominal; 300 data sets give a binomial sd of 1.3 points, the percentile bootstrap with
    # 40 clusters runs a little narrow
    assert 0.91 <= cover_boot <= 0.99, cover_boot
    assert cover_wilson < 0.6, cover_wilson  # states counted as independent: far too narrow


def test_clustered_bootstrap_matches_wilson_when_states_are_independent():
    rng = np.random.default_rng(3)
    y = rng.random(2000) < 0.3
    groups = np.arange(y.size)  # every state its own cluster
    ci = clustered_proportion(y, groups, n_boot=2000, seed=1)
    lo, hi = wilson(int(y.sum()), y.size)
    assert abs(ci.lo - lo) < 0.006 and abs(ci.hi - hi) < 0.006


def test_weighted_auroc_equals_auroc_of_the_repeated_data():
    rng = np.random.default_rng(0)
    s = np.round(rng.random(200), 2)  # with ties
    y = rng.random(200) < 0.5
    w = rng.integers(0, 4, size=(3, 200)).astype(float)
    got = weighted_auroc(s, y, w)
    for r in range(3):
        rep = np.repeat(np.arange(200), w[r].astype(int))
        assert math.isclose(got[r], auroc(s[rep], y[rep]), rel_tol=1e-12)


def test_clustered_auroc_interval_contains_the_estimate_and_widens_with_correlation():
    rng = np.random.default_rng(5)
    traj_effect = rng.normal(size=20)
    groups = np.repeat(np.arange(20), 50)
    y = rng.random(1000) < 1 / (1 + np.exp(-2 * traj_effect[groups]))
    s = traj_effect[groups] + rng.normal(scale=1.0, size=1000)
    ci = clustered_auroc(s, y, groups, seed=0)
    assert math.isclose(ci.estimate, auroc(s, y))
    assert ci.lo < ci.estimate < ci.hi
    indep = clustered_auroc(s, y, np.arange(1000), seed=0)
    assert (ci.hi - ci.lo) > 1.5 * (indep.hi - indep.lo)


def test_evaluate_with_groups_reports_trajectory_intervals():
    rng = np.random.default_rng(1)
    unsafe, groups = _correlated(rng)
    v = np.where(unsafe, 0.2, 0.8) + rng.normal(scale=0.3, size=unsafe.size)
    m = evaluate(v, ~unsafe, 0.5, groups=groups)
    plain = evaluate(v, ~unsafe, 0.5)
    assert m.ci_method == "trajectory-bootstrap" and plain.ci_method == "wilson"
    assert m.n_groups == N_TRAJ and m.auroc_ci is not None and plain.auroc_ci is None
    assert m.unsafe_acc == plain.unsafe_acc  # the point estimate does not change
    assert m.unsafe_acc_ci[0] <= m.unsafe_acc <= m.unsafe_acc_ci[1]
    assert math.isclose(m.false_safe_rate, 1 - m.unsafe_acc)


def test_bootstrap_mean_covers_the_mean_of_a_known_distribution():
    rng = np.random.default_rng(11)
    hits = sum(
        (ci := bootstrap_mean(rng.exponential(2.0, 30), n_boot=1000, seed=i)).lo <= 2.0 <= ci.hi
        for i in range(300)
    )
    assert 0.88 <= hits / 300 <= 0.99  # percentile bootstrap of a skewed mean at n = 30: ~93 %


def test_bootstrap_statistic_sees_the_data_itself_at_unit_counts():
    v = np.array([1.0, 2.0, 4.0])
    ci = bootstrap_statistic(3, lambda c: float(c @ v / c.sum()), n_boot=500)
    assert ci.estimate == 7 / 3 and 1.0 <= ci.lo <= ci.hi <= 4.0
