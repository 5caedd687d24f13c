"""Campaign state machine on block_brake: action sequence, restart from stored data, determinism."""

import itertools

import numpy as np
import pytest

from prism_core.campaign.actions import Done, NeedLabels, NeedTrajectories, Train
from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.keys import LabelKey
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.errors import InputError
from prism_core.scenarios import get_scenario

sim = TrajectoryKey.sim
LOG_A = TrajectoryKey.upload("a" * 40)  # an uploaded robot log, named by its content

SMALL = dict(
    scenario="block_brake",
    n0=2,
    n_i=2,
    iterations=2,
    init_stride=4,
    coarse_stride=8,
    fine_stride=1,
    window=3,
    delta=0.2,
    beta=0.5,
    n_val=2,
    n_test=2,
    val_stride=4,
    test_stride=4,
    dr={},
    seed=3,
    monitor={"max_epochs": 40},
)


@pytest.fixture(scope="module")
def scenario():
    return get_scenario("block_brake")


def _run(cfg, scenario, store=None, max_actions=None):
    store = store or MemoryStore()
    done = drive(
        CampaignPlanner(cfg, scenario),
        store,
        LocalExecutor(scenario, cfg, nthread=1),
        max_actions=max_actions,
    )
    return store, done


def test_first_actions_follow_the_roles(scenario):
    cfg = CampaignConfig(**SMALL)
    roles = cfg.roles()
    assert roles.val == [sim(0), sim(1)] and roles.test == [sim(2), sim(3)]
    assert cfg.new_keys(0) == [sim(4), sim(5)] and cfg.new_keys(2) == [sim(8), sim(9)]
    assert [str(k) for k in roles.val] == ["sim-0", "sim-1"]
    store, planner = MemoryStore(), CampaignPlanner(cfg, scenario)
    a = planner.next_action(store)
    assert isinstance(a, NeedTrajectories) and a.seeds == [0, 1, 2, 3, 4, 5]
    for s in a.seeds:
        store.put_trajectory(sim(s), scenario.nominal(s))
    b = planner.next_action(store)
    assert isinstance(b, NeedLabels)
    # every 4th state of the 6 trajectories, once each (repeats = 1)
    expected = sum(len(range(0, len(store.trajectories[sim(s)]), 4)) for s in range(6))
    assert len(b.requests) == expected == len(set(b.requests))


def test_full_run_produces_table_rows_and_fine_windows(scenario):
    cfg = CampaignConfig(**SMALL)
    store, done = _run(cfg, scenario)
    assert isinstance(done, Done)
    rows = done.rows
    assert [r.iteration for r in rows] == [0, 1, 2]
    assert [r.n_trajectories for r in rows] == [2, 4, 6]
    assert all(b.n_labels == a.n_labels + b.n_new_labels for a, b in itertools.pairwise(rows))
    for r in rows[1:]:
        assert r.n_new_labels == r.n_coarse + r.n_fine
        assert r.n_fine <= round(cfg.beta / (1 - cfg.beta) * r.n_coarse)  # the β budget
        assert r.threshold is not None and r.threshold >= 0
    assert rows[-1].n_test > 0 and 0 <= rows[-1].unsafe_acc <= 1
    assert set(store.monitors) == {0, 1, 2}


def test_interrupted_campaign_resumes_without_relabeling(scenario):
    cfg = CampaignConfig(**SMALL)
    ref_store, ref_done = _run(cfg, scenario)
    store = MemoryStore()
    steps = 0
    while True:  # kill the driver after every single action, restart with a fresh planner
        if isinstance(_run(cfg, scenario, store, max_actions=1)[1], Done):
            break
        steps += 1
    assert steps > 5
    # every label was computed exactly once, and the result equals the uninterrupted run
    assert store.label_puts == len(store.labels) == len(ref_store.labels)
    assert set(store.labels) == set(ref_store.labels)
    assert [r.model_dump() for r in _run(cfg, scenario, store)[1].rows] == [
        r.model_dump() for r in ref_done.rows
    ]


def test_train_is_reissued_until_its_row_is_stored_and_reuses_the_monitor(scenario):
    cfg = CampaignConfig(**{**SMALL, "iterations": 0})
    store, _ = _run(cfg, scenario)
    mon = store.monitors[0]
    del store.rows[0]  # killed after storing the monitor, before its row
    a = CampaignPlanner(cfg, scenario).next_action(store)
    assert isinstance(a, Train) and a.iteration == 0
    _run(cfg, scenario, store)
    assert store.monitors[0] is mon and 0 in store.rows


def test_requests_are_deterministic_and_depend_on_the_seed(scenario):
    cfg = CampaignConfig(**SMALL)
    a, _ = _run(cfg, scenario)
    b, _ = _run(cfg, scenario)
    assert sorted(a.labels) == sorted(b.labels)
    c, _ = _run(CampaignConfig(**{**SMALL, "seed": 4}), scenario)
    assert {k.dr_seed for k in c.labels}.isdisjoint({k.dr_seed for k in a.labels})


def test_repeats_label_each_state_with_distinct_dr_seeds(scenario):
    cfg = CampaignConfig(**{**SMALL, "repeats": 2, "iterations": 0, "dr": {"friction": (0.5, 1.5)}})
    store, _ = _run(cfg, scenario)
    by_state: dict[tuple[str, int], set[int]] = {}
    for k in store.labels:
        by_state.setdefault((k.trajectory, k.state_index), set()).add(k.dr_seed)
    assert all(len(s) == 2 for s in by_state.values())
    lab = next(iter(store.labels.values()))
    assert 0.5 <= lab.dr_factors["friction"] <= 1.5


@pytest.mark.parametrize("acq", ["margin", "ensemble"])
def test_label_free_acquisition_asks_for_coarse_and_fine_at_once(scenario, acq):
    cfg = CampaignConfig(
        **{**SMALL, "acquisition": acq, "iterations": 1, "monitor": {"max_epochs": 40, "members": 2}}
    )
    _store, done = _run(cfg, scenario)
    r = done.rows[1]
    assert r.n_new_labels == r.n_coarse + r.n_fine and r.n_fine > 0


def test_uploaded_trajectories_come_first_and_must_be_stored(scenario):
    cfg = CampaignConfig(**{**SMALL, "uploaded": [str(LOG_A)]})
    assert cfg.roles().val == [LOG_A, sim(0)]
    with pytest.raises(InputError, match=str(LOG_A)):
        CampaignPlanner(cfg, scenario).next_action(MemoryStore())
    store = MemoryStore()
    store.put_trajectory(LOG_A, scenario.nominal(99))
    a = CampaignPlanner(cfg, scenario).next_action(store)
    assert isinstance(a, NeedTrajectories) and 99 not in a.seeds and a.seeds[0] == 0


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"fine_stride": 9}, "fine_stride"),
        ({"delta": 1.5}, "delta"),
        ({"acquisition": "ensemble"}, "members"),
        ({"sim_seeds": [1, 2]}, "needs 10 trajectories"),
        ({"dr": {"gravity": (1, 2)}}, "unknown DR factors"),
        ({"bogus": 1}, "bogus"),
    ],
)
def test_bad_configs_name_the_field(patch, match):
    with pytest.raises(InputError, match=match):
        CampaignConfig.from_dict({**SMALL, **patch})


def test_config_round_trips_through_dict():
    cfg = CampaignConfig(**SMALL)
    assert CampaignConfig.from_dict(cfg.to_dict()) == cfg
    assert isinstance(LabelKey(sim(1), 2, 3), tuple)
    assert np.isfinite(cfg.rule().fine_budget(10))


def test_nominal_contacts_are_left_out_of_training_and_metrics_unless_kept(scenario):
    """The task's own contacts (reason nominal_contact) are not fallback failures: by default xy,
    which every trainer, metric and experiment reads labels through, drops them; the refinement
    never opens a window on one."""
    from dataclasses import replace

    from prism_core.engine.labels import Reason

    cfg = CampaignConfig(**SMALL)
    store, _ = _run(cfg, scenario)
    planner = CampaignPlanner(cfg, scenario)
    val = planner.base_requests(store)[0]
    marked = val[::3]
    for key in marked:  # relabel a third of them as contacts the nominal task made itself
        store.labels[key] = replace(store.labels[key], safe=False, reason=Reason.NOMINAL_CONTACT)
    x, y = planner.xy(store, val)
    assert len(y) == len(val) - len(marked) and x.shape[0] == len(y)
    _, yk = planner.xy(store, val, keep_excluded=True)
    assert len(yk) == len(val)
    kept = CampaignPlanner(CampaignConfig(**SMALL, exclude_nominal_contact=False), scenario)
    _, y_all = kept.xy(store, val)
    assert len(y_all) == len(val) and (~y_all).sum() >= len(marked)

    # refinement: a trajectory whose coarse states all touched the scene gets no fine window
    traj = cfg.new_keys(1)[0]
    coarse = planner.requests(traj, range(0, len(store.trajectories[traj]), cfg.coarse_stride))
    for key in coarse:
        store.labels[key] = replace(store.labels[key], safe=False, reason=Reason.NOMINAL_CONTACT)
    chosen = planner.refinement(store, 1).requests
    assert [k for k in chosen if k.trajectory == traj] == coarse


def test_baselines_never_read_an_uploaded_key_as_a_seed():
    from prism_core.campaign.baselines import ensure_trajectories

    class _NoSimulation:
        def nominal(self, seed):
            raise AssertionError(f"simulated seed {seed} for an uploaded key")

    with pytest.raises(InputError, match="not in the campaign store"):
        ensure_trajectories(MemoryStore(), _NoSimulation(), [LOG_A])


class _Prefetching(LocalExecutor):
    """Records what drive hands it to prefetch, and what it is asked to run."""

    def __init__(self, scenario, cfg):
        super().__init__(scenario, cfg, nthread=1)
        self.prefetched: list[list[int]] = []
        self.ran: list[int] = []

    def prefetch(self, seeds):
        self.prefetched.append(list(seeds))

    def nominal(self, seed):
        self.ran.append(seed)
        return super().nominal(seed)


def test_drive_prefetches_every_later_seed_once_and_never_an_earlier_one(scenario):
    cfg = CampaignConfig(**SMALL)
    every = [k.seed for k in cfg.source_keys()]
    ex = _Prefetching(scenario, cfg)
    store = MemoryStore()
    drive(CampaignPlanner(cfg, scenario), store, ex)
    # at the first nominal runs: all of the config's seeds, the asked ones first
    assert ex.prefetched == [every] and sorted(ex.ran) == sorted(every)

    # resumed at iteration 1's nominal runs: only its seeds and the later ones
    resumed = MemoryStore()
    steps = 0
    while not any(k.seed in (s.seed for s in cfg.new_keys(1)) for k in resumed.trajectories):
        drive(CampaignPlanner(cfg, scenario), resumed, LocalExecutor(scenario, cfg, nthread=1), max_actions=1)
        steps += 1
        if steps > 50:
            raise AssertionError("iteration 1 never asked for its trajectories")
    for key in cfg.new_keys(1) + cfg.new_keys(2):  # as if killed while storing iteration 1's runs
        resumed.trajectories.pop(key, None)
    again = _Prefetching(scenario, cfg)
    drive(CampaignPlanner(cfg, scenario), resumed, again)
    later = [k.seed for k in cfg.new_keys(1) + cfg.new_keys(2)]
    assert again.prefetched == [later] and sorted(again.ran) == sorted(later)
