"""RobotLog <-> Trajectory through the scenario's own log adapter (``scenario.log_adapter()``)."""

from __future__ import annotations

from typing import Any

import mujoco

from prism_core.engine.trajectory import Trajectory
from prism_core.logs.adapters import LogScenario, phase_markers
from prism_core.logs.limits import max_samples
from prism_core.logs.model import LogSummary, RobotLog
from prism_core.logs.reader import DEFAULT_MAX_GAP, DEFAULT_MIN_DURATION, Source, check_rate, read_mcap


def scenario_rate_hz(scenario: LogScenario) -> float:
    """The rate of the scenario's nominal trajectories: one state per controller period."""
    return 1.0 / float(scenario.model().opt.timestep * scenario.control_decimation)


def scenario_row_bytes(scenario: LogScenario) -> int:
    """Bytes one resampled state takes in a trajectory: physics row, controller row, time, phase."""
    model = scenario.model()
    physics: int = mujoco.mj_stateSize(model, scenario.state_spec)
    controller = scenario.controller_dim or 0
    return 8 * (physics + controller + 1) + 2


def check_options(scenario: LogScenario, rate_hz: float | None) -> None:
    """``rate_hz`` at most the scenario's control rate: a replay starts at a controller period, so
    states between periods (and a controller memory rebuilt at another rate) would be invented."""
    check_rate(rate_hz, scenario_rate_hz(scenario))


def read_log_for_scenario(
    source: Source,
    scenario: LogScenario,
    *,
    rate_hz: float | None = None,
    min_duration: float = DEFAULT_MIN_DURATION,
    max_gap: float | None = DEFAULT_MAX_GAP,
    name: str | None = None,
) -> RobotLog:
    """Read a log with the scenario's joint order and rate; a floating base needs odometry."""
    check_options(scenario, rate_hz)
    adapter = scenario.log_adapter()
    return read_mcap(
        source,
        joint_names=adapter.joint_names(),
        rate_hz=rate_hz if rate_hz is not None else scenario_rate_hz(scenario),
        require_base=adapter.has_base,
        min_duration=min_duration,
        max_gap=max_gap,
        max_rate_hz=scenario_rate_hz(scenario),
        sample_limit=max_samples(scenario_row_bytes(scenario)),
        name=name,
    )


def log_to_trajectory(
    log: RobotLog, scenario: LogScenario, scene: dict[str, Any] | None = None
) -> Trajectory:
    """An uploaded trajectory (``source='uploaded'``, no seed); the scene supplies the non-robot state."""
    scene = dict(scene or {})
    adapter = scenario.log_adapter()
    notes = adapter.check_scene(scene)
    traj = adapter.trajectory_from_robot_states(log.states, scene, log.rate_hz, log.phases)
    if log.summary is not None:
        log.summary.notes.extend(n for n in notes if n not in log.summary.notes)
        traj.extra = {**traj.extra, "log": log.summary.to_dict()}
    return traj


def check_scene(scenario: LogScenario, scene: dict[str, Any] | None) -> list[str]:
    """The scene checked before the log is read (InputError naming the field); notes about it."""
    return scenario.log_adapter().check_scene(dict(scene or {}))


def import_log(
    source: Source, scenario: LogScenario, scene: dict[str, Any] | None = None, **read_kw: Any
) -> tuple[Trajectory, LogSummary]:
    """File -> (trajectory, summary) in one call: what an upload does. The scene and options are
    checked before the file is read."""
    check_scene(scenario, scene)
    check_options(scenario, read_kw.get("rate_hz"))
    log = read_log_for_scenario(source, scenario, **read_kw)
    assert log.summary is not None  # read_mcap always fills it
    return log_to_trajectory(log, scenario, scene), log.summary


def trajectory_to_log(traj: Trajectory, scenario: LogScenario) -> RobotLog:
    """The robot part of a trajectory, as a log would have recorded it (for export)."""
    scenario.check_trajectory(traj)
    adapter = scenario.log_adapter()
    states = adapter.robot_states(traj)
    states.time = states.time - states.time[0]
    return RobotLog(
        joint_names=adapter.joint_names(),
        states=states,
        phases=phase_markers(traj),
        rate_hz=traj.rate_hz,
        has_base=adapter.has_base,
    )
