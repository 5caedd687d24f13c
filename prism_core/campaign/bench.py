"""Labeling as a campaign does it, against the engine alone and against ``mujoco.rollout``.

A real refinement iteration: the scenario's campaign (its defaults) is driven up to iteration
``k``, whose label requests (coarse, then fine windows) are the benchmark's work; everything
before (the nominal runs, the initial labels, monitor k - 1) is set up through the label cache,
unmeasured. The work is then labeled fresh, in rounds, each round running every way side by side
on the same requests so that the machine's load falls on all of them alike:

- ``campaign``: ``campaign.run.label_requests`` on the in-process executor (one thread): the
  action's requests cut across trajectories into chunks, each one engine run (what every runner
  does);
- ``per_trajectory``: what main did before: one engine call per trajectory and 256-request chunk,
  its default slots (an eighth of the call, 16..256);
- ``engine_64``: the engine's own bench setting, all the states in one run at 64 slots, recording
  its controls;
- ``mujoco_rollout``: those rollouts again with ``mujoco.rollout`` (the calling thread), the
  engine's recorded controls open loop from the same states for the same steps, DR applied to a
  model per rollout: the physics alone.

Every figure is CPU time of this process (all runs are single-threaded), so other processes on
a shared machine count for none. Labels per CPU-second depend on how long the rollouts run, so
the ratios are also given per physics step.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from prism_core.campaign.actions import Done, NeedLabels, NeedTrajectories, Train
from prism_core.campaign.config import CampaignConfig, scenario_config
from prism_core.campaign.keys import LabelKey
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import Executor, LocalExecutor, execute_train, label_requests, nominals
from prism_core.campaign.store import MemoryStore
from prism_core.campaign.work import LabelWork
from prism_core.engine.randomization import DRDraw
from prism_core.engine.rollout import EngineStats, Outcome, RolloutEngine
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.errors import InputError

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario

MODES = ("campaign", "per_trajectory", "engine_64", "mujoco_rollout")


@dataclass
class ModeFigures:
    cpu_s: float = 0.0
    labels: int = 0
    steps: int = 0  # physics substeps simulated

    def labels_per_cpu_s(self) -> float:
        return self.labels / max(self.cpu_s, 1e-12)

    def steps_per_cpu_s(self) -> float:
        return self.steps / max(self.cpu_s, 1e-12)


@dataclass
class CampaignBench:
    scenario: str
    scenario_version: str
    iteration: int
    requests: int
    trajectories: int
    actions: list[str]
    rounds: int
    modes: dict[str, ModeFigures] = field(default_factory=lambda: {m: ModeFigures() for m in MODES})
    shares: dict[str, float] = field(default_factory=dict)  # the campaign path's engine time

    def to_dict(self) -> dict[str, Any]:
        m = self.modes
        e64 = max(m["engine_64"].labels_per_cpu_s(), 1e-12)
        per = {
            k: {
                "cpu_s": v.cpu_s,
                "labels": v.labels,
                "steps": v.steps,
                "labels_per_cpu_s": v.labels_per_cpu_s(),
                "steps_per_cpu_s": v.steps_per_cpu_s(),
            }
            for k, v in m.items()
        }
        return {
            "scenario": self.scenario,
            "scenario_version": self.scenario_version,
            "iteration": self.iteration,
            "requests": self.requests,
            "trajectories": self.trajectories,
            "actions": self.actions,
            "rounds": self.rounds,
            "modes": per,
            "campaign_shares": self.shares,
            "campaign_over_engine_64": m["campaign"].labels_per_cpu_s() / e64,
            "per_trajectory_over_engine_64": m["per_trajectory"].labels_per_cpu_s() / e64,
            "engine_64_over_mujoco_rollout": m["engine_64"].steps_per_cpu_s()
            / max(m["mujoco_rollout"].steps_per_cpu_s(), 1e-12),
        }


# ---------------------------------------------------------------------------- the set-up


def iteration_work(
    sc: Scenario,
    config: CampaignConfig,
    iteration: int,
    setup: Executor,
    progress: Callable[[str], object] = lambda message: None,
) -> tuple[MemoryStore, list[NeedLabels]]:
    """Drive the campaign until iteration ``iteration`` asks for labels; its label actions
    (coarse, fine windows) with a store holding everything they need. Each action is labeled
    through ``setup`` once it is known (the next one depends on it)."""
    if not 1 <= iteration <= config.iterations:
        last = config.iterations
        raise InputError(f"--iteration must be a refinement iteration, 1..{last}, got {iteration}")
    planner = CampaignPlanner(config, sc)
    store = MemoryStore()
    actions: list[NeedLabels] = []
    while True:
        action = planner.next_action(store)
        if isinstance(action, Done):
            break
        if isinstance(action, NeedTrajectories):
            progress(f"set-up: {len(action.seeds)} nominal runs")
            for seed, traj in nominals(setup, action.seeds):
                store.put_trajectory(TrajectoryKey.sim(seed), traj)
        elif isinstance(action, NeedLabels):
            if action.purpose.startswith(f"iteration {iteration}:"):
                actions.append(action)
            progress(f"set-up: {len(action.requests)} labels ({action.purpose})")
            label_requests(store, setup, action)
        elif isinstance(action, Train):
            if action.iteration >= iteration:
                break
            progress(f"set-up: training monitor {action.iteration}")
            execute_train(planner, store, action)
    if not actions:
        raise InputError(f"iteration {iteration} asked for no labels")
    return store, actions


# ---------------------------------------------------------------------------- the modes


def _cpu() -> float:
    return time.process_time()


def _campaign(
    sc: Scenario, config: CampaignConfig, store: MemoryStore, actions: list[NeedLabels], stats: EngineStats
) -> tuple[float, int, int]:
    fresh = MemoryStore()
    fresh.trajectories = store.trajectories
    executor = _StatsExecutor(sc, config, stats)
    t0 = _cpu()
    for action in actions:
        label_requests(fresh, executor, action)
    return _cpu() - t0, len(fresh.labels), executor.steps


class _StatsExecutor(LocalExecutor):
    """The in-process executor (one thread), adding up the engine's step and time accounting."""

    def __init__(self, sc: Scenario, config: CampaignConfig, stats: EngineStats) -> None:
        super().__init__(sc, config, nthread=1)
        self.stats, self.steps = stats, 0

    def label(self, work: LabelWork) -> list[Any]:
        from prism_core.engine.labeling import label_states

        states = work.states()
        draws = [DRDraw.draw(self.config.dr_ranges(), s) for s in work.dr_seeds()]
        part = EngineStats()
        labels = label_states(
            self.scenario, states.physics, states.controller, draws, refs=states.refs, nthread=1, stats=part
        )
        self.steps += part.steps_simulated
        for k in ("physics_time", "control_time", "judge_time", "wall_time"):
            setattr(self.stats, k, getattr(self.stats, k) + getattr(part, k))
        return labels


def _per_trajectory(
    sc: Scenario, config: CampaignConfig, store: MemoryStore, actions: list[NeedLabels]
) -> tuple[float, int, int]:
    """main's label path before issue 21: per trajectory, 256-request chunks, n/8 slots (16..256)."""
    from prism_core.engine.labeling import label_states

    ranges = config.dr_ranges()
    labels = steps = 0
    t0 = _cpu()
    for action in actions:
        by_traj: dict[TrajectoryKey, list[LabelKey]] = {}
        for r in action.requests:
            by_traj.setdefault(r.trajectory, []).append(r)
        for key, reqs in by_traj.items():
            traj = store.trajectories[key]
            for start in range(0, len(reqs), 256):
                work = LabelWork.on(traj, key, reqs[start : start + 256])
                states = work.states()
                draws = [DRDraw.draw(ranges, s) for s in work.dr_seeds()]
                part = EngineStats()
                done = label_states(
                    sc,
                    states.physics,
                    states.controller,
                    draws,
                    refs=states.refs,
                    nthread=1,
                    slots=min(256, max(16, len(work) // 8)),
                    stats=part,
                )
                labels += len(done)
                steps += part.steps_simulated
    return _cpu() - t0, labels, steps


def _engine_64(
    sc: Scenario, physics: np.ndarray, controller: np.ndarray, draws: list[DRDraw]
) -> tuple[float, list[Outcome], int]:
    engine = RolloutEngine(sc, slots=64, nthread=1, record_controls=True)
    t0 = _cpu()
    outcomes = engine.run(physics, controller, draws, sc.t_max)
    return _cpu() - t0, outcomes, engine.stats.steps_simulated


class _MujocoRollout:
    """The engine's rollouts as open-loop ``mujoco.rollout`` calls: from each trigger row (as
    ``mjSTATE_FULLPHYSICS`` + warm start, the row's other inputs held as controls), the recorded
    controls, one model per rollout carrying its DR factors."""

    def __init__(self, sc: Scenario, physics: np.ndarray, draws: list[DRDraw]) -> None:
        from mujoco.batch import Batch

        from prism_core.engine.dr_apply import BatchDR
        from prism_core.engine.state_layout import state_slices

        self.sc = sc
        model = sc.model()
        batch = Batch(model, 1, 1)
        dr = BatchDR(sc.dr_plan(), batch)
        self.models = []
        for d in draws:
            dr.write(np.zeros(1, dtype=np.int32), [d])
            m = copy.copy(model)
            batch.get_model(0, m)
            self.models.append(m)
        self.user_spec = int(mujoco.mjtState.mjSTATE_USER)
        self.ctrl = state_slices(model, self.user_spec)["ctrl"]
        full, user = int(mujoco.mjtState.mjSTATE_FULLPHYSICS), self.user_spec
        self.full = np.empty((len(physics), mujoco.mj_stateSize(model, full)))
        self.user = np.empty((len(physics), mujoco.mj_stateSize(model, user)))
        self.warm = np.empty((len(physics), model.nv))
        self.data = mujoco.MjData(model)
        for i, row in enumerate(physics):
            mujoco.mj_setState(model, self.data, row, sc.state_spec)
            mujoco.mj_getState(model, self.data, self.full[i], full)
            mujoco.mj_getState(model, self.data, self.user[i], user)
            self.warm[i] = self.data.qacc_warmstart

    def run(self, outcomes: list[Outcome], group: int = 64) -> tuple[float, int]:
        """Replay every rollout for exactly the substeps the engine simulated: one call per run
        of up to ``group`` rollouts of one length (no padding, the very same steps)."""
        from mujoco import rollout

        dec = self.sc.control_decimation
        by_length: dict[int, list[int]] = {}
        for i, o in enumerate(outcomes):
            by_length.setdefault(o.simulated, []).append(i)
        cpu, steps = 0.0, 0
        with rollout.Rollout(nthread=0) as runner:
            for length, same in sorted(by_length.items()):
                for start in range(0, len(same), group):
                    items = same[start : start + group]
                    control = np.repeat(self.user[items][:, None, :], length, axis=1)
                    for j, i in enumerate(items):
                        recorded = outcomes[i].controls
                        assert recorded is not None  # the engine run recorded them
                        control[j, :, self.ctrl] = np.repeat(recorded, dec, axis=0)[:length]
                    models = [self.models[i] for i in items]
                    t0 = _cpu()
                    runner.rollout(
                        models,
                        self.data,
                        self.full[items],
                        control,
                        control_spec=self.user_spec,
                        initial_warmstart=self.warm[items],
                    )
                    cpu += _cpu() - t0
                    steps += len(items) * length
        return cpu, steps


def run_campaign_bench(
    sc: Scenario,
    *,
    iteration: int = 1,
    rounds: int = 2,
    setup: Executor | None = None,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[str], object] = lambda message: None,
) -> CampaignBench:
    config = scenario_config(sc.name, **(overrides or {}))
    store, actions = iteration_work(sc, config, iteration, setup or LocalExecutor(sc, config), progress)
    requests = [r for a in actions for r in a.requests]
    whole = LabelWork(requests, store.trajectories)
    states = whole.states()
    draws = [DRDraw.draw(config.dr_ranges(), s) for s in whole.dr_seeds()]
    out = CampaignBench(
        sc.name,
        sc.version,
        iteration,
        len(requests),
        len({r.trajectory for r in requests}),
        [a.purpose for a in actions],
        rounds,
    )
    # warm: the controller's and judge's first-call costs (model copies compiled on first use)
    _engine_64(sc, states.physics[:64], states.controller[:64], draws[:64])
    stats = EngineStats()
    replay: _MujocoRollout | None = None

    def campaign(tag: str) -> None:
        progress(f"{tag}: the campaign's label path ({len(requests)} labels)")
        cpu, n, steps = _campaign(sc, config, store, actions, stats)
        _add(out.modes["campaign"], cpu, n, steps)

    def per_trajectory(tag: str) -> None:
        progress(f"{tag}: per trajectory, as main did")
        cpu, n, steps = _per_trajectory(sc, config, store, actions)
        _add(out.modes["per_trajectory"], cpu, n, steps)

    def engine(tag: str) -> None:
        nonlocal replay
        progress(f"{tag}: one engine run at 64 slots")
        cpu, outcomes, steps = _engine_64(sc, states.physics, states.controller, draws)
        _add(out.modes["engine_64"], cpu, len(outcomes), steps)
        progress(f"{tag}: mujoco.rollout, the same states and steps")
        if replay is None:
            replay = _MujocoRollout(sc, states.physics, draws)
        cpu, steps = replay.run(outcomes)
        _add(out.modes["mujoco_rollout"], cpu, len(outcomes), steps)

    ways = [campaign, per_trajectory, engine]
    for r in range(rounds):  # each round in another order: none is always first after the set-up
        for way in ways[r % 3 :] + ways[: r % 3]:
            way(f"round {r + 1}/{rounds}")
    wall = max(stats.wall_time, 1e-12)
    out.shares = {
        "physics": stats.physics_time / wall,
        "controller": stats.control_time / wall,
        "judge": stats.judge_time / wall,
        "other": max(0.0, wall - stats.physics_time - stats.control_time - stats.judge_time) / wall,
    }
    return out


def _add(m: ModeFigures, cpu: float, labels: int, steps: int) -> None:
    m.cpu_s += cpu
    m.labels += labels
    m.steps += steps
