"""block_brake_random: V_stop known in closed form, and what the V_stop machinery must achieve on it
(issue 22): labels agree with the closed form, repeated rollouts recover V_stop within their
intervals, adaptive repeats go to the states whose stop is random, and the epistemic method needs
fewer rollouts than uniform sampling to reach a fixed Brier to V_stop (fixed seeds)."""

import numpy as np
import pytest

from prism_core.campaign.config import scenario_config
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.engine.labeling import label_states
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.intervals import wilson
from prism_core.scenarios import get_scenario
from prism_core.scenarios.block_brake_random import KD_RANGE, travel


@pytest.fixture(scope="module")
def sc():
    return get_scenario("block_brake_random")


def _states(sc, n, seed):
    rng = np.random.default_rng(seed)
    gap, speed = rng.uniform(0.02, 1.0, n), rng.uniform(0.0, 2.6, n)
    return gap, speed, sc.make_states(gap, speed)


def test_every_label_is_the_closed_form_at_its_brake_draw(sc):
    gap, speed, phys = _states(sc, 120, 0)
    ranges = DRRanges.from_dict(sc.campaign_defaults["dr"])
    draws = [DRDraw.draw(ranges, 7000 + i) for i in range(gap.size)]
    labels = label_states(sc, phys, np.zeros((gap.size, 1)), draws, nthread=1)
    u = np.array([d.kd for d in draws])
    assert [lab.safe for lab in labels] == (travel(speed, u) < gap).tolist()
    assert {d.damping for d in draws} == {1.0}  # only the brake varies


def test_repeated_rollouts_recover_v_stop_within_their_intervals(sc):
    gap, _, phys = _states(sc, 40, 1)
    v = sc.stop_probability(phys)
    assert ((v > 0.1) & (v < 0.9)).sum() >= 10  # the set holds random stops, not only sure ones
    ranges = DRRanges.from_dict(sc.campaign_defaults["dr"])
    r = 24
    draws = [DRDraw.draw(ranges, 100_000 + i * r + j) for i in range(gap.size) for j in range(r)]
    labels = label_states(sc, np.repeat(phys, r, axis=0), np.zeros((gap.size * r, 1)), draws, nthread=1)
    k = np.array([sum(lab.safe for lab in labels[i * r : (i + 1) * r]) for i in range(gap.size)])
    covered = [lo <= p <= hi for p, (lo, hi) in zip(v, (wilson(int(ki), r) for ki in k), strict=True)]
    assert np.mean(covered) >= 0.9  # 95 % intervals, 40 states
    assert np.abs(k / r - v).mean() < 0.08


def test_closed_form_is_a_probability_over_the_brake_range(sc):
    _, _, phys = _states(sc, 200, 2)
    v = sc.stop_probability(phys)
    assert np.all((v >= 0) & (v <= 1))
    narrow = sc.stop_probability(phys, (1.0, 1.0))
    assert set(np.unique(narrow)) <= {0.0, 1.0}
    assert np.array_equal(narrow == 1.0, sc.true_stoppable(phys))
    # a stronger brake range can only make a stop likelier to be safe
    stronger = sc.stop_probability(phys, (KD_RANGE[0] + 0.3, KD_RANGE[1] + 0.3))
    assert np.all(stronger >= v - 1e-12) and np.any(stronger > v)


SMALL = dict(
    iterations=5,
    n_test=6,
    test_stride=2,
    val_repeats=8,
    test_repeats=8,
    monitor={"max_epochs": 120},
)
EPISTEMIC = dict(
    acquisition="epistemic", max_repeats=8, repeat_share=0.3, monitor={"members": 4, "max_epochs": 120}
)


def _campaign(sc, **over):
    cfg = scenario_config("block_brake_random", **(SMALL | over))
    store = MemoryStore()
    done = drive(CampaignPlanner(cfg, sc), store, LocalExecutor(sc, cfg, nthread=1))
    assert done is not None
    return cfg, store, done.rows


@pytest.mark.slow
def test_adaptive_repeats_go_to_random_states_and_estimate_their_v_stop(sc):
    cfg, store, rows = _campaign(sc, **EPISTEMIC)
    assert sum(r.n_repeats for r in rows) > 0
    by_state: dict = {}
    for key, lab in store.labels.items():
        if key.trajectory in cfg.roles().train:
            by_state.setdefault((key.trajectory, key.state_index), []).append(lab.safe)
    physics = {k: store.trajectories[k].physics for k in {t for t, _ in by_state}}
    v = {s: float(sc.stop_probability(physics[s[0]][s[1]][None])[0]) for s in by_state}
    repeated = [s for s, out in by_state.items() if len(out) > 1]
    followed = [s for s, out in by_state.items() if len(out) >= 4]
    assert len(repeated) >= 10 and len(followed) >= 3
    random = [s for s in by_state if 0.02 < v[s] < 0.98]
    # repeats were spent where the stop is random, far above that share among all labeled states
    share_repeated = np.mean([0.02 < v[s] < 0.98 for s in repeated])
    assert share_repeated >= 0.8
    assert share_repeated > 3 * len(random) / len(by_state)
    # ... and where outcomes kept disagreeing and the state was followed, k of n estimates V_stop:
    # the closed form inside the Wilson interval
    covered = [lo <= v[s] <= hi for s in followed for lo, hi in [wilson(sum(by_state[s]), len(by_state[s]))]]
    assert np.mean(covered) >= 0.8


@pytest.mark.slow
def test_the_epistemic_method_reaches_a_brier_with_fewer_rollouts_than_uniform(sc):
    def rollouts_to(rows, target):
        return next((r.n_rollouts for r in rows if r.vstop_brier <= target), np.inf)

    _, _, uniform = _campaign(sc, acquisition="uniform")
    _, _, epistemic = _campaign(sc, **EPISTEMIC)
    target = uniform[-1].vstop_brier  # what uniform reaches with all its rollouts
    assert rollouts_to(epistemic, target) < 0.75 * uniform[-1].n_rollouts
