"""The risk at the button: importance-weighted estimates on labels with a known answer."""

import math

import numpy as np
import pytest

from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.learning.risk import button_risk, design_weights, voronoi_cells
from prism_core.learning.sampling import WindowRule, uniform_indices, window_candidates
from prism_core.scenarios import get_scenario


def test_voronoi_cells_partition_the_trajectory():
    cells = voronoi_cells([0, 10, 20, 22, 24, 40], 50)
    assert math.isclose(cells.sum(), 50)
    assert cells[1] == 10 and cells[3] == 2  # coarse stride 10, fine stride 2
    rep = voronoi_cells([5, 5, 15], 20)  # a repeated state shares its cell: [-0.5, 10) / 2
    assert rep[0] == rep[1] == 5.25 and rep[2] == 9.5


def test_weighted_estimate_undoes_the_fine_windows_oversampling():
    # one run of 1000 states, unsafe on [400, 520): the true unsafe share of instants is 12 %
    n, truth = 1000, 0.12
    unsafe = np.zeros(n, dtype=bool)
    unsafe[400:520] = True
    coarse = uniform_indices(n, 20)
    flip = np.flatnonzero(np.diff(unsafe[coarse].astype(int)) != 0)  # coarse states next to a change
    trig = coarse[np.unique(np.r_[flip, flip + 1])]
    rule = WindowRule(coarse_stride=20, fine_stride=2, window=20, beta=0.5)
    fine = window_candidates(n, trig, np.ones(trig.size), rule, coarse)
    idx = np.sort(np.r_[coarse, fine])
    w, q = design_weights(["t"] * idx.size, idx, {"t": n})
    assert math.isclose(w.sum(), 1.0) and q.max() == pytest.approx(0.5)  # 1 label per 2 states
    est = float(np.sum(w * unsafe[idx]))
    naive = float(unsafe[idx].mean())
    assert abs(est - truth) < 0.01 < abs(naive - truth)


@pytest.fixture(scope="module")
def campaign():
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(
        scenario="block_brake",
        iterations=4,
        n0=3,
        n_i=6,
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
        monitor={"max_epochs": 60},
        seed=1,
        sim_seed_start=7000,
    )
    store, planner = MemoryStore(), CampaignPlanner(cfg, sc)
    drive(planner, store, LocalExecutor(sc, cfg, nthread=1))
    return sc, cfg, planner, store


def test_block_brake_weighted_risk_recovers_the_closed_form_rate(campaign):
    """Monitor k judged on iteration k+1's PRISM labels (coarse + fine windows, importance
    weighted), pooled over k, against the closed form on every instant of the same runs."""
    sc, cfg, planner, store = campaign
    v, y, runs, w, true_unsafe, true_fs = [], [], [], [], [], []
    for k in range(cfg.iterations):
        mon = store.monitors[k]
        chosen = planner.refinement(store, k + 1).requests
        keys = [r.trajectory for r in chosen]
        wk, _ = design_weights(
            keys, [r.state_index for r in chosen], {t: len(store.trajectories[t]) for t in keys}
        )
        x, yk = planner.xy(store, chosen, keep_excluded=True)
        v.append(mon.predict(x))
        y.append(yk)
        runs += [f"{k}/{t}" for t in keys]
        w.append(wk)
        for t in dict.fromkeys(keys):  # the truth on every instant of the run
            tr = store.trajectories[t]
            ok = sc.true_stoppable(tr.physics)
            passed = mon.predict(sc.features(tr.physics, tr.controller)) >= cfg.alpha
            true_unsafe.append(np.mean(~ok))
            true_fs.append(np.mean(passed & ~ok))
    v, y, w = np.concatenate(v), np.concatenate(y), np.concatenate(w)
    est = button_risk(v, y, runs, w, cfg.alpha, source="PRISM", n_boot=1000)
    truth_unsafe, truth_fs = float(np.mean(true_unsafe)), float(np.mean(true_fs))
    assert est.n_runs == cfg.iterations * cfg.n_i
    assert est.p_unsafe.lo <= truth_unsafe <= est.p_unsafe.hi
    assert abs(est.p_unsafe.estimate - truth_unsafe) < 0.3 * truth_unsafe
    assert est.p_false_safe.lo <= truth_fs <= est.p_false_safe.hi
    # unweighted, PRISM's labels over-count the boundary region the fine windows sit on
    assert float(np.mean(~y)) > 1.5 * truth_unsafe
