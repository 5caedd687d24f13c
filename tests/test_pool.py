"""prism_core's process pool: nominal runs prefetched ahead and handed over through disk, label
works one per process; the same trajectories and labels as in this process."""

from __future__ import annotations

import numpy as np
import pytest

from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.keys import LabelKey
from prism_core.campaign.pool import PoolExecutor, WorkerPool
from prism_core.campaign.run import LocalExecutor
from prism_core.campaign.work import LabelWork
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.scenarios import get_scenario

CFG = CampaignConfig(scenario="block_brake", dr={"friction": (0.5, 1.5)})


def test_prefetched_runs_are_the_in_process_runs_and_leave_no_spool_behind():
    sc = get_scenario("block_brake")
    with PoolExecutor(CFG, workers=2) as pool:
        pool.prefetch([5, 6, 7, 8])
        pool.prefetch([6, 9])  # asked again: still one run each
        assert sorted(pool.pool._nominals) == [5, 6, 7, 8, 9]
        got = dict(pool.nominal_many([8, 5, 9]))
        assert sorted(got) == [5, 8, 9]
        for seed, traj in got.items():
            ref = sc.nominal(seed)
            assert np.array_equal(traj.physics, ref.physics) and traj.seed == seed
        assert pool.nominal(6).seed == 6
        assert sorted(pool.pool._nominals) == [7]  # taken runs are forgotten, their files deleted
        spool = pool.pool._spool
        assert sorted(p.name for p in spool.iterdir()) == ["sim-7.npz"]
    assert not spool.exists()


def test_label_works_run_one_per_process_with_the_in_process_labels():
    sc = get_scenario("block_brake")
    trajs = {TrajectoryKey.sim(s): sc.nominal(s) for s in (1, 2)}
    reqs = [LabelKey(k, i, 7 * i + k.seed) for k, t in trajs.items() for i in range(0, len(t), 5)]
    works = [LabelWork(reqs[:40], trajs), LabelWork(reqs[40:], trajs), LabelWork([], trajs)]
    with PoolExecutor(CFG, workers=2) as pool:
        out = list(pool.label_many(works))
        assert sorted(id(w) for w, _ in out) == sorted(id(w) for w in works)  # each work once
        local = LocalExecutor(sc, CFG, nthread=1)
        for work, labels in out:
            assert [lab.to_dict() for lab in labels] == [lab.to_dict() for lab in local.label(work)]
        assert pool.computed_labels == len(reqs)


def test_a_pool_runs_one_scenario_only():
    with WorkerPool("block_brake", 1) as pool, pytest.raises(ValueError, match="block_brake pool"):
        PoolExecutor(CampaignConfig(scenario="g1_conveyor"), pool)
