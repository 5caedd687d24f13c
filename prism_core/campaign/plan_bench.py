"""How long the planner takes per call as a campaign grows (``prism bench planning``).

Drives a whole campaign in memory and times every ``CampaignPlanner.next_action`` call (labeling and
training are not timed), grouped by the iteration they plan for. A planner that kept nothing
would replay every earlier iteration's refinement on every call, so its time per call grows with K;
the figure that matters is the ratio of the last iteration's planning time to the first's.

It uses the planner's public API only, so the same file run with another checkout's
``prism_core`` on ``PYTHONPATH`` times that checkout's planner side by side
(``python prism_core/campaign/plan_bench.py --json``).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from prism_core.campaign.actions import Done, Train
from prism_core.campaign.config import scenario_config
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive, execute_train
from prism_core.campaign.store import MemoryStore
from prism_core.scenarios import get_scenario

#: a block_brake campaign sized so that planning, not training, is what a call costs
SETTINGS: dict[str, Any] = {
    "n0": 3,
    "n_i": 3,
    "n_test": 2,
    "dr": {},
    "monitor": {"max_epochs": 3, "hidden": [8]},
}


def planning_times(scenario: str = "block_brake", iterations: int = 17, **overrides: Any) -> dict[str, Any]:
    """Per iteration k: the planner's calls while planning k (seconds), and the call returning Train(k)."""
    cfg = scenario_config(scenario, **(SETTINGS | {"iterations": iterations} | overrides))
    sc = get_scenario(cfg.scenario)
    store = MemoryStore()
    planner = CampaignPlanner(cfg, sc)
    executor = LocalExecutor(sc, cfg, nthread=1)
    per_iteration = [0.0] * (iterations + 1)
    train_call = [0.0] * (iterations + 1)
    current = 0
    while True:
        t0 = time.perf_counter()
        action = planner.next_action(store)
        dt = time.perf_counter() - t0
        if isinstance(action, Done):
            break
        per_iteration[current] += dt
        if isinstance(action, Train):
            train_call[action.iteration] = dt
            execute_train(planner, store, action)
            current = min(action.iteration + 1, iterations)
        else:
            drive(planner, store, executor, max_actions=1)
    # iteration k's own refinement varies with what its trajectories hold; average three at each
    # end so that the ratio reads the growth with K, not one iteration's windows
    ends = max(1, min(3, iterations // 2))
    first = sum(per_iteration[1 : 1 + ends]) / ends
    last = sum(per_iteration[iterations + 1 - ends : iterations + 1]) / ends
    return {
        "scenario": cfg.scenario,
        "iterations": iterations,
        "acquisition": cfg.acquisition,
        "planning_seconds_per_iteration": [round(t, 6) for t in per_iteration],
        "train_call_seconds": [round(t, 6) for t in train_call],
        "averaged_iterations_at_each_end": ends,
        "ratio_last_to_first": round(last / first, 3) if first > 0 else None,
        "train_call_ratio_last_to_first": (
            round(train_call[iterations] / train_call[1], 3) if train_call[1] > 0 else None
        ),
    }


def table(result: dict[str, Any]) -> str:
    rows = [
        f"| {k} | {1e3 * p:.1f} | {1e3 * t:.1f} |"
        for k, (p, t) in enumerate(
            zip(result["planning_seconds_per_iteration"], result["train_call_seconds"], strict=True)
        )
        if k > 0
    ]
    return "\n".join(
        [
            f"planning time per iteration, {result['scenario']} ({result['acquisition']}), "
            f"K = {result['iterations']}",
            "| k | all calls (ms) | the Train(k) call (ms) |",
            "|---|---|---|",
            *rows,
            f"ratio of the last {result['averaged_iterations_at_each_end']} iterations' planning time "
            f"to the first {result['averaged_iterations_at_each_end']}': {result['ratio_last_to_first']} "
            f"(the Train(K) call over the Train(1) call: {result['train_call_ratio_last_to_first']})",
        ]
    )


if __name__ == "__main__":  # run with another checkout on PYTHONPATH to time its planner
    got = planning_times()
    sys.stdout.write((json.dumps(got) if "--json" in sys.argv else table(got)) + "\n")
