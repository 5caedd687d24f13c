"""Labeling throughput against bare physics on the same model, measured side by side.

efficiency_ratio = (physics steps/s simulated while labeling) / (bare ``Batch.step`` steps/s with
the same model, number of simulations and threads, and no Python in the loop). The rest of the
labeling wall time goes to the controller (policy inference), the judge, slot refills and the
per-period call overhead; ``shares`` says how much each took.
"""

from __future__ import annotations

import os
import resource
import time
from typing import Any

import mujoco
import numpy as np
from mujoco.batch import Batch

from prism_core.errors import InputError
from prism_core.labeling import derive_dr_seed, label_states
from prism_core.randomization import DRDraw, DRRanges
from prism_core.rollout import EngineStats
from prism_core.scenarios.base import Scenario
from prism_core.trajectory import Trajectory


def collect_states(sc: Scenario, n: int, trajectories: list[Trajectory] | None = None,
                   max_seeds: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """n trigger states spread evenly over nominal trajectories (given, or seeds 0, 1, ...)."""
    phys, ctrl = [], []
    total = 0
    seeds = iter(range(max_seeds))
    given = iter(trajectories or [])
    while total < n:
        traj = next(given, None) if trajectories else None
        if traj is None:
            if trajectories:
                break
            seed = next(seeds, None)
            if seed is None:
                break
            traj = sc.nominal(seed)
        phys.append(traj.physics)
        ctrl.append(traj.controller)
        total += len(traj)
    if not phys:
        raise InputError("no trigger states to benchmark on")
    p, c = np.concatenate(phys), np.concatenate(ctrl)
    idx = np.linspace(0, len(p) - 1, num=min(n, len(p))).round().astype(np.int64)
    return p[idx], c[idx]


def bare_steps_per_s(sc: Scenario, physics: np.ndarray, controller: np.ndarray, nsim: int,
                     nthread: int, nstep: int, min_time: float = 1.0) -> float:
    """Batch.step from the trigger states, ctrl held at the fallback's first command."""
    model = sc.model()
    batch = Batch(model, nsim, nthread)
    rows = np.resize(np.arange(len(physics)), nsim)
    ctl = sc.fallback()
    mem = ctl.begin(physics[rows], controller[rows])
    done, elapsed = 0, 0.0
    while elapsed < min_time:
        batch.state[:] = physics[rows]
        qpos, qvel = batch.bind("qpos")[:], batch.bind("qvel")[:]
        batch.bind("ctrl")[:] = ctl.control(qpos, qvel, np.zeros(nsim), mem.copy())
        t0 = time.perf_counter()
        batch.step(nstep=nstep)
        elapsed += time.perf_counter() - t0
        done += nsim * nstep
    return done / elapsed


def run_bench(sc: Scenario, *, states: int = 256, slots: int | None = None, nthread: int | None = None,
              groups: int = 1, dr: bool = True, seed: int = 0,
              trajectories: list[Trajectory] | None = None) -> dict[str, Any]:
    nthread = nthread or (os.cpu_count() or 1)
    physics, controller = collect_states(sc, states, trajectories)
    n = len(physics)
    ranges = DRRanges() if dr else DRRanges.none()
    draws = [DRDraw.draw(ranges, derive_dr_seed(seed, "bench", i, 0)) for i in range(n)]
    stats = EngineStats()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    labels = label_states(sc, physics, controller, draws, slots=slots, nthread=nthread, groups=groups,
                          stats=stats)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    steps_per_rollout = stats.steps_simulated / max(1, stats.rollouts)
    labeling_rate = stats.steps_simulated / stats.wall_time
    bare = bare_steps_per_s(sc, physics, controller, stats.slots, nthread,
                            nstep=max(sc.control_decimation, round(steps_per_rollout)))
    wall = stats.wall_time
    other = max(0.0, wall - stats.physics_time - stats.control_time - stats.judge_time)
    return {
        "scenario": sc.name,
        "scenario_version": sc.version,
        "states": n,
        "slots": stats.slots,
        "nthread": nthread,
        "groups": stats.groups,
        "dr": dr,
        "model": {"nq": sc.model().nq, "nv": sc.model().nv, "nu": sc.model().nu,
                  "ngeom": sc.model().ngeom, "timestep": sc.model().opt.timestep},
        "bare_steps_per_s": bare,
        "labeling_steps_per_s": labeling_rate,
        "physics_steps_per_s_inside_rollout": stats.steps_simulated / max(stats.physics_time, 1e-12),
        "rollouts_per_s": stats.rollouts / wall,
        "steps_per_rollout": steps_per_rollout,
        "steps_to_decision_per_rollout": stats.steps_to_decision / max(1, stats.rollouts),
        "t_max_steps": round(sc.t_max / sc.model().opt.timestep),
        "wall_s": wall,
        "shares": {
            "physics": stats.physics_time / wall,
            "controller": stats.control_time / wall,
            "judge": stats.judge_time / wall,
            "other": other / wall,
        },
        "controller_time_share": stats.control_time / wall,
        "unsafe_ratio": sum(1 for lab in labels if not lab.safe) / max(1, n),
        "peak_rss_mb": rss1 / 1024.0,
        "rss_growth_mb": (rss1 - rss0) / 1024.0,
        "efficiency_ratio": labeling_rate / bare,
    }


def mujoco_version() -> str:
    return mujoco.__version__
