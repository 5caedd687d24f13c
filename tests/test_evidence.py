"""Statistics over repeated campaigns on constructed monitors whose answer is known."""

import math

import numpy as np

from prism_core.experiments.evidence import CampaignMonitors, Evaluated, Scored, headline, summarize

VAL = [f"v{i}" for i in range(4)]
TEST = [f"t{i}" for i in range(5)]


def _scored(keys, unsafe_acc, n=40):
    """A set where exactly ``unsafe_acc`` of every trajectory's unsafe states score below α."""
    v, y, g = [], [], []
    for k in keys:
        n_unsafe = n // 2
        caught = round(unsafe_acc * n_unsafe)
        v += [0.1] * caught + [0.9] * (n_unsafe - caught) + [0.9] * (n - n_unsafe)
        y += [False] * n_unsafe + [True] * (n - n_unsafe)
        g += [k] * n
    return Scored(np.array(v), np.array(y), np.array(g, dtype=object), 0.5)


def _campaign(prism_acc, base_acc, labels):
    prism = [
        Evaluated(f"it{k}", n, 3 * (k + 1), _scored(VAL, a), _scored(TEST, a))
        for k, (a, n) in enumerate(zip(prism_acc, labels, strict=True))
    ]
    base = Evaluated("exp", 1000, 3 * len(labels), _scored(VAL, base_acc), _scored(TEST, base_acc))
    vol = Evaluated("vol", labels[-1], 3 * len(labels), _scored(VAL, 0.5), _scored(TEST, 0.5))
    return CampaignMonitors(prism, base, vol)


def test_headline_ratio_counts_the_labels_at_the_first_iteration_reaching_the_baseline():
    labels = [200, 400, 600, 800]
    camps = [
        _campaign([0.5, 0.7, 0.9, 0.95], 0.9, labels),  # reaches at iteration 2: 600 labels
        _campaign([0.5, 0.95, 0.95, 0.95], 0.9, labels),  # at iteration 1: 400
    ]
    h = headline(camps, VAL, TEST, n_boot=300, seed=0)
    u = h["unsafe_acc"]
    assert [c["iteration"] for c in u["per_campaign"]] == [2, 1]
    assert math.isclose(u["ratio"], (600 + 400) / 2000)
    # every trajectory is alike, so resampling trajectories cannot move the choice: the interval
    # spans only the two campaigns' own ratios
    assert math.isclose(u["ratio_ci"][0], 0.4) and math.isclose(u["ratio_ci"][1], 0.6)
    # the test difference at the chosen iterations: 0.9 - 0.9 and 0.95 - 0.9
    assert math.isclose(u["test_difference_at_chosen"]["estimate"], 0.025, abs_tol=1e-9)
    eq = h["equal_labels"]["unsafe_acc"]  # final PRISM (0.95) against matched volume (0.5)
    assert math.isclose(eq["estimate"], 0.45, abs_tol=1e-9)


def test_headline_is_infinite_when_a_campaign_never_reaches_the_baseline():
    labels = [200, 400]
    camps = [_campaign([0.5, 0.6], 0.9, labels), _campaign([0.9, 0.9], 0.9, labels)]
    u = headline(camps, VAL, TEST, n_boot=300, seed=0)["unsafe_acc"]
    assert u["campaigns_reaching"] == 1 and math.isinf(u["ratio"]) and math.isinf(u["ratio_ci"][1])
    assert 0.15 < u["share_of_replicates_reaching"] < 0.35  # replicates drawing only campaign 1: 1/4


def test_summary_reports_mean_sd_and_an_interval_per_position():
    camps = [_campaign([0.5, 0.7], 0.9, [100, 200]), _campaign([0.7, 0.9], 0.9, [120, 220])]
    rows = summarize([[*c.prism, c.base_exp] for c in camps], TEST, n_boot=200, seed=0)
    assert [r["name"] for r in rows] == ["it0", "it1", "exp"]
    u = rows[1]["unsafe_acc"]
    assert math.isclose(u["mean"], 0.8) and math.isclose(u["sd"], math.sqrt(0.02))
    assert u["ci"][0] <= 0.8 <= u["ci"][1] and rows[1]["n_labels"]["mean"] == 210
