"""The one label path (prism_core.campaign.work): what every executor calls gives the labels the
engine gives on the planner's own DR draws, however the states are split between processes."""

from __future__ import annotations

import numpy as np

from prism_core.campaign.config import CampaignConfig, draw_for
from prism_core.campaign.keys import LabelKey
from prism_core.campaign.run import LocalExecutor
from prism_core.campaign.work import TriggerStates, label_trigger_states, run_nominals
from prism_core.engine.labeling import StateRef, label_states
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.scenarios import get_scenario


def _fields(labels):
    return [
        (
            lab.trajectory,
            lab.state_index,
            lab.phase,
            lab.dr_seed,
            lab.safe,
            str(lab.reason),
            lab.steps,
            repr(lab.decision_time),
            sorted(lab.dr_factors.items()),
        )
        for lab in labels
    ]


def test_every_executor_path_gives_the_engines_labels_on_the_planners_draws():
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(scenario="block_brake", dr={"friction": (0.5, 1.5)})
    [(seed, traj)] = run_nominals(sc, [3])
    assert seed == 3 and np.array_equal(traj.physics, sc.nominal(3).physics)
    key = TrajectoryKey.sim(3)
    requests = [LabelKey(key, i, 100 + i) for i in range(0, len(traj), max(1, len(traj) // 9))]
    idx = [r.state_index for r in requests]
    expected = label_states(
        sc,
        traj.physics[idx],
        traj.controller[idx],
        [draw_for(cfg, r) for r in requests],
        refs=[StateRef("sim-3", i, traj.phase_names[int(traj.phase[i])]) for i in idx],
        nthread=1,
    )
    assert _fields(LocalExecutor(sc, cfg, nthread=1).label(traj, key, requests)) == _fields(expected)

    # as the process pool fans a chunk out: row subsets, each labeled on its own, joined in order
    states = TriggerStates.of_requests(traj, key, requests)
    seeds = [r.dr_seed for r in requests]
    parts = np.array_split(np.arange(len(requests)), 2)
    joined = [
        lab
        for part in parts
        for lab in label_trigger_states(
            sc, cfg.dr_ranges(), states.rows(part), [seeds[i] for i in part], nthread=1, slots=3
        )
    ]
    assert _fields(joined) == _fields(expected)
