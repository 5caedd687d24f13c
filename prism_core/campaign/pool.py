"""Local worker processes that run nominal seeds and label batches: an Executor on all cores.

One process per core, each with a single-threaded engine: physics *and* the policy's inference
then run in parallel (in one process the ONNX and numpy parts of a control period serialize).
Each process builds the scenario once, in its initializer, as an RQ worker does at start-up.

Nominal runs may be started ahead (``prefetch``): the config fixes every seed a campaign will
ask for, so they run side by side on all cores instead of a few at a time between labeling
rounds. A worker writes its trajectory to a spool folder and hands back only the path, so
prefetched runs wait on disk, not in memory, until they are asked for.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING

from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.work import LabelWork, TriggerStates, label_trigger_states, run_nominals, warm_up
from prism_core.engine.labels import Label
from prism_core.engine.randomization import DRRanges
from prism_core.engine.trajectory import Trajectory

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario

_SCENARIO: Scenario | None = None  # the worker process's scenario, built once by _init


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


def _scenario() -> Scenario:
    assert _SCENARIO is not None, "a pool job ran outside a pool worker"
    return _SCENARIO


def _nominal_to(seed: int, path: str) -> str:
    [(_, trajectory)] = run_nominals(_scenario(), [seed])
    trajectory.save(path, compress=False)  # read back once and deleted: not worth compressing
    return path


def _label(ranges: DRRanges, states: TriggerStates, dr_seeds: list[int]) -> list[Label]:
    return label_trigger_states(_scenario(), ranges, states, dr_seeds, nthread=1)


class WorkerPool:
    """The processes of one scenario; any number of executors (configs) may share them."""

    def __init__(self, scenario: str, workers: int | None = None) -> None:
        self.scenario = scenario
        self.workers = max(1, workers or os.cpu_count() or 1)
        # spawn: a forked child would inherit torch's and onnxruntime's thread pools mid-state
        self._pool = ProcessPoolExecutor(
            self.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_init,
            initargs=(scenario, os.getpid()),
        )
        self._spool = Path(tempfile.mkdtemp(prefix=f"prism-{scenario}-nominal-"))
        self._nominals: dict[int, Future[str]] = {}
        self._lock = threading.Lock()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self._spool, ignore_errors=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def submit_nominal(self, seed: int) -> Future[str]:
        """The run of ``seed`` (started now unless it is running or done): its spooled file."""
        with self._lock:
            fut = self._nominals.get(seed)
            if fut is None:
                fut = self._pool.submit(_nominal_to, seed, str(self._spool / f"sim-{seed}.npz"))
                self._nominals[seed] = fut
            return fut

    def take_nominal(self, seed: int, fut: Future[str]) -> Trajectory:
        """The finished run, loaded; its spooled file is removed (the caller keeps it)."""
        path = Path(fut.result())
        traj = Trajectory.load(path)
        with self._lock:
            self._nominals.pop(seed, None)
        path.unlink(missing_ok=True)
        return traj

    def submit_label(
        self, ranges: DRRanges, states: TriggerStates, dr_seeds: list[int]
    ) -> Future[list[Label]]:
        return self._pool.submit(_label, ranges, states, dr_seeds)


class PoolExecutor:
    """prism_core's Executor on a ``WorkerPool``: label works run side by side, one per process."""

    def __init__(
        self, config: CampaignConfig, pool: WorkerPool | None = None, workers: int | None = None
    ) -> None:
        if pool is not None and pool.scenario != config.scenario:
            raise ValueError(f"a {pool.scenario} pool cannot run {config.scenario} work")
        self.config = config
        self.owns_pool = pool is None
        self.pool = pool if pool is not None else WorkerPool(config.scenario, workers)
        self.workers = self.pool.workers
        self.computed_labels = 0

    def close(self) -> None:
        if self.owns_pool:
            self.pool.close()

    def __enter__(self) -> PoolExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def nominal(self, seed: int) -> Trajectory:
        return self.pool.take_nominal(seed, self.pool.submit_nominal(seed))

    def prefetch(self, seeds: Sequence[int]) -> None:
        for seed in seeds:
            self.pool.submit_nominal(seed)

    def nominal_many(self, seeds: Sequence[int]) -> Iterator[tuple[int, Trajectory]]:
        futures = {self.pool.submit_nominal(s): s for s in seeds}
        for fut in as_completed(futures):
            yield futures[fut], self.pool.take_nominal(futures[fut], fut)

    def label(self, work: LabelWork) -> list[Label]:
        [(_, labels)] = list(self.label_many([work]))
        return labels

    def label_many(self, works: Sequence[LabelWork]) -> Iterator[tuple[LabelWork, list[Label]]]:
        """Each work is one engine run in one process; they are handed back as they finish."""
        ranges = self.config.dr_ranges()
        futures: dict[Future[list[Label]], LabelWork] = {}
        for work in works:
            if len(work):
                futures[self.pool.submit_label(ranges, work.states(), work.dr_seeds())] = work
            else:
                yield work, []
        for fut in as_completed(futures):
            labels = fut.result()
            self.computed_labels += len(labels)
            yield futures[fut], labels


def shared_pool(scenario: str, workers: int | None = None) -> WorkerPool:
    """One pool per (scenario, workers) in this process, kept for its lifetime: experiments make
    many sessions (one per config) that should not each start processes."""
    key = (scenario, max(1, workers or os.cpu_count() or 1))
    pool = _SHARED.get(key)
    if pool is None:
        import atexit

        pool = _SHARED[key] = WorkerPool(scenario, key[1])
        atexit.register(pool.close)
    return pool


_SHARED: dict[tuple[str, int], WorkerPool] = {}
