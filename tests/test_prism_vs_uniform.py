"""PRISM vs uniform sampling on block_brake, where the stop-or-crash boundary is known exactly.

Both methods see the same trajectory stream (3 initial + 3 per iteration). Uniform labels every
3rd state of every trajectory; PRISM labels iteration 0 the same way and later trajectories at a
coarse stride of 12 plus fine windows where the current monitor's loss reaches the validation
quantile. Each monitor is scored on the closed-form truth of ~20k fresh nominal states. Training on
a handful of unsafe states is noisy, so the curves are averaged over 4 campaign seeds (each with its
own trajectories) before asking how many labels each method needs to reach the target.
"""

import numpy as np
import pytest

from prism_core.campaign.baselines import ensure_labels, labels_to_reach, train_on, uniform_requests
from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.learning.metrics import evaluate
from prism_core.scenarios import get_scenario

TARGET_UNSAFE_ACC = 0.9
SEEDS = range(4)
BASE = dict(
    scenario="block_brake",
    n0=3,
    n_i=3,
    iterations=8,
    init_stride=3,
    coarse_stride=12,
    fine_stride=1,
    window=6,
    delta=0.1,
    beta=0.5,
    n_val=4,
    n_test=0,
    val_stride=3,
    dr={},
    monitor={"max_epochs": 150},
)


@pytest.fixture(scope="module")
def truth():
    sc = get_scenario("block_brake")
    trajs = [sc.nominal(s) for s in range(50_000, 50_150)]
    phys = np.concatenate([t.physics for t in trajs])
    x = np.concatenate([sc.features(t.physics, t.controller) for t in trajs])
    known = np.abs(sc.boundary_distance(phys)) > sc.boundary_tolerance(phys)  # closed form is exact here
    return x[known], sc.true_stoppable(phys)[known]


def _curves(seed, truth):
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(**BASE, seed=seed, sim_seed_start=1000 * seed)
    store, planner = MemoryStore(), CampaignPlanner(cfg, sc)
    executor = LocalExecutor(sc, cfg, nthread=1)
    done = drive(planner, store, executor)
    x, y = truth
    prism = [
        (r.n_labels, evaluate(store.monitors[r.iteration].predict(x), y).unsafe_acc, r.unsafe_ratio)
        for r in done.rows
    ]
    uniform = []
    for k in range(cfg.iterations + 1):  # full-buffer uniform at the same trajectory exposure
        sel = uniform_requests(planner, store, cfg.train_keys(k), cfg.init_stride)
        ensure_labels(store, executor, sel, "uniform")
        mon, _, n, ratio = train_on(planner, store, sel, [], seed=seed + 100 + k)
        uniform.append((n, evaluate(mon.predict(x), y).unsafe_acc, ratio))
    return np.array(prism), np.array(uniform)


@pytest.mark.slow
def test_prism_reaches_the_unsafe_accuracy_target_with_fewer_labels(truth):
    runs = [_curves(s, truth) for s in SEEDS]
    prism = np.mean([p for p, _ in runs], axis=0)  # columns: labels, unsafe acc, train unsafe ratio
    uniform = np.mean([u for _, u in runs], axis=0)
    n_prism = labels_to_reach(prism[:, 0], prism[:, 1], TARGET_UNSAFE_ACC)
    n_uniform = labels_to_reach(uniform[:, 0], uniform[:, 1], TARGET_UNSAFE_ACC)
    print(
        f"\nunsafe acc >= {TARGET_UNSAFE_ACC}: PRISM {n_prism:.0f} labels, uniform {n_uniform:.0f} labels, "
        f"ratio {n_prism / n_uniform:.2f}"
    )
    print("PRISM  ", np.round(prism, 3).tolist())
    print("uniform", np.round(uniform, 3).tolist())
    # both get there on this easy boundary, and PRISM with at most 3/4 of the labels
    assert np.isfinite(n_uniform) and np.isfinite(n_prism)
    assert n_prism <= 0.75 * n_uniform
    # the mechanism: PRISM's training buffer is richer in the rare unsafe class at every refinement
    assert (prism[1:, 2] > uniform[1:, 2]).all()
    # and it never needs more labels per trajectory than uniform
    assert (prism[:, 0] <= uniform[:, 0]).all()
