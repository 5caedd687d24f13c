"""Planning is linear in K: what an iteration decided is kept, so a planner call does the same work
at iteration 17 as at iteration 1 (issue 21), and the decisions stay those of a fresh planner."""

from prism_core.campaign.actions import Done, Train
from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive, execute_train
from prism_core.campaign.store import MemoryStore
from prism_core.scenarios import get_scenario

CFG = dict(
    scenario="block_brake",
    n0=2,
    n_i=1,
    iterations=6,
    init_stride=6,
    coarse_stride=12,
    fine_stride=2,
    window=4,
    n_val=2,
    n_test=1,
    val_stride=6,
    test_stride=6,
    dr={},
    monitor={"max_epochs": 5},
)


class CountingStore(MemoryStore):
    """A MemoryStore that counts the label lookups a planner makes (its cost grows with them)."""

    def __init__(self) -> None:
        super().__init__()
        self.looked_up = 0

    def get_labels(self, keys):
        self.looked_up += len(keys)
        return super().get_labels(keys)


def test_a_planner_call_costs_the_same_at_every_iteration():
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(**CFG)
    store = CountingStore()
    planner = CampaignPlanner(cfg, sc)
    computed = []
    refine = planner._refine

    def counting(store_, k):
        computed.append(k)
        return refine(store_, k)

    planner._refine = counting  # type: ignore[method-assign]
    executor = LocalExecutor(sc, cfg, nthread=1)
    drive(planner, store, executor)
    # every refinement was computed once (a blocked one — loss waits for its coarse labels — twice)
    assert sorted(set(computed)) == list(range(1, cfg.iterations + 1))
    assert all(computed.count(k) <= 2 for k in set(computed))
    # done: another call recomputes nothing and looks up no label
    before, n_computed = store.looked_up, len(computed)
    assert isinstance(planner.next_action(store), Done)
    assert len(computed) == n_computed
    assert store.looked_up == before


def test_the_call_that_trains_iteration_k_looks_up_no_more_at_k_17_than_at_k_1():
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(**CFG | {"iterations": 8})
    store = CountingStore()
    planner = CampaignPlanner(cfg, sc)
    executor = LocalExecutor(sc, cfg, nthread=1)
    refine = planner._refine
    in_refine = [0]

    def counting(store_, k):  # an iteration's own refinement work is done once; leave it out
        before = store.looked_up
        got = refine(store_, k)
        in_refine[0] += store.looked_up - before
        return got

    planner._refine = counting  # type: ignore[method-assign]
    per_train_call = []
    while True:
        before, refining = store.looked_up, in_refine[0]
        action = planner.next_action(store)
        if isinstance(action, Done):
            break
        if isinstance(action, Train):
            per_train_call.append(store.looked_up - before - (in_refine[0] - refining))
            execute_train(planner, store, action)
            continue
        drive(planner, store, executor, max_actions=1)
    # each Train call checks only its own iteration's new labels (one trajectory's worth here),
    # never the K iterations before it
    later = per_train_call[1:]
    assert max(later) <= 2 * min(later)


def test_a_fresh_planner_decides_what_the_caching_one_decided():
    sc = get_scenario("block_brake")
    cfg = CampaignConfig(**CFG)
    store = MemoryStore()
    planner = CampaignPlanner(cfg, sc)
    drive(planner, store, LocalExecutor(sc, cfg, nthread=1))
    fresh = CampaignPlanner(cfg, sc)
    for k in range(1, cfg.iterations + 1):
        assert fresh.refinement(store, k).requests == planner.refinement(store, k).requests
