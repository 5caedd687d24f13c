"""Local worker processes that run prism_core's labeling engine and nominal task.

One process per core, each with a single-threaded engine: physics *and* the policy's inference
then run in parallel (in one process the ONNX and numpy parts of a control period serialize).
Each process builds the scenario once, in its initializer, as an RQ worker does at start-up.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any

import numpy as np

from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.keys import LabelKey
from prism_core.campaign.work import TriggerStates, label_trigger_states, run_nominals, warm_up
from prism_core.engine.labels import Label
from prism_core.engine.randomization import DRRanges
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey

_SCENARIO: Any = None  # the worker process's scenario, built once by _init


def _exit_with_parent(parent: int) -> None:
    # a killed runner must not leave idle workers behind (the pool cannot tell them to stop)
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(0)


def _init(scenario_name: str, parent: int) -> None:
    global _SCENARIO
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from prism_core.scenarios import get_scenario

    _SCENARIO = get_scenario(scenario_name)
    warm_up(_SCENARIO)  # now, not inside the first job


def _nominal(seed: int) -> Trajectory:
    [(_, trajectory)] = run_nominals(_SCENARIO, [seed])
    return trajectory


def _label(ranges: DRRanges, states: TriggerStates, dr_seeds: list[int]) -> list[Label]:
    return label_trigger_states(_SCENARIO, ranges, states, dr_seeds, nthread=1)


class ProcessExecutor:
    """prism_core's Executor on a pool of local processes; ``label`` fans one chunk out to all."""

    def __init__(
        self,
        config: CampaignConfig,
        workers: int | None = None,
    ) -> None:
        self.config = config
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.computed_labels = 0
        # spawn: a forked child would inherit torch's and onnxruntime's thread pools mid-state
        self._pool = ProcessPoolExecutor(
            self.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_init,
            initargs=(config.scenario, os.getpid()),
        )

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ProcessExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def nominal(self, seed: int) -> Trajectory:
        return self._pool.submit(_nominal, seed).result()

    def nominal_many(self, seeds: Sequence[int]) -> Iterator[tuple[int, Trajectory]]:
        futures: dict[Future[Trajectory], int] = {self._pool.submit(_nominal, s): s for s in seeds}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()

    def label(self, trajectory: Trajectory, key: TrajectoryKey, requests: Sequence[LabelKey]) -> list[Label]:
        states = TriggerStates.of_requests(trajectory, key, requests)
        seeds = [r.dr_seed for r in requests]
        ranges = self.config.dr_ranges()
        parts = np.array_split(np.arange(len(requests)), min(self.workers, len(requests)))
        futures = [
            self._pool.submit(_label, ranges, states.rows(part), [seeds[i] for i in part]) for part in parts
        ]
        out: list[Label] = []
        for fut in futures:  # in order: labels must line up with the requests
            out.extend(fut.result())
        self.computed_labels += len(out)
        return out
