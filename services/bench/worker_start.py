"""`prism bench worker-start`: seconds from starting a `prism worker` process to its ready line.

A worker is ready once RQ has registered it and it listens on its queue (``runner.READY``): the
moment a restarted or newly scaled worker can take a job. Measured per scenario set, repeated,
with the interpreter's own bare start-up (``python -c pass``) timed in the same run as the floor
that no worker can beat; the machine is shared, so the ratio to that floor is the figure to compare.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from prism_core.errors import PrismError
from services.procs import ROOT, child_env

READY_MARK = "ready (scenarios:"


@dataclass
class StartFigure:
    scenarios: list[str]
    seconds: list[float]
    python_floor: list[float]

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)

    @property
    def floor(self) -> float:
        return statistics.median(self.python_floor)


def _python_floor() -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    return time.perf_counter() - t0


def time_one_start(scenarios: list[str], redis_url: str, timeout: float = 120.0) -> float:
    """Start one worker on a fresh SQLite database and queue; seconds until it says it is ready."""
    with tempfile.TemporaryDirectory() as tmp:
        env = child_env(
            keep=("PRISM_ASSETS",),
            PRISM_DATABASE_URL=f"sqlite:///{Path(tmp) / 'bench.db'}",
            PRISM_REDIS_URL=redis_url,
            PRISM_QUEUE_NAME=f"bench-start-{uuid.uuid4().hex[:8]}",
            PRISM_SCENARIOS=",".join(scenarios),
        )
        argv = [sys.executable, "-m", "services.cli", "worker", *(f"--scenario={s}" for s in scenarios)]
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, cwd=ROOT, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stderr is not None
            seen: list[str] = []
            while True:
                line = proc.stderr.readline()
                if READY_MARK in line:
                    return time.perf_counter() - t0
                if not line:  # exited without becoming ready
                    raise PrismError(f"the worker exited before it was ready: {''.join(seen[-5:]).strip()}")
                seen.append(line)
                if time.perf_counter() - t0 > timeout:
                    raise PrismError(f"the worker was not ready after {timeout:.0f} s")
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def run(scenario_sets: list[list[str]], repeats: int, redis_url: str) -> list[StartFigure]:
    figures = []
    for scenarios in scenario_sets:
        seconds, floor = [], []
        for _ in range(repeats):  # alternate with the floor so both see the same background load
            floor.append(_python_floor())
            seconds.append(time_one_start(scenarios, redis_url))
        figures.append(StartFigure(list(scenarios), seconds, floor))
    return figures


def as_dict(f: StartFigure) -> dict[str, object]:
    return asdict(f) | {"median_s": f.median, "python_floor_s": f.floor, "ratio_to_floor": f.median / f.floor}
