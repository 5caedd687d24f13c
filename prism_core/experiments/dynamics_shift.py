"""A stand-in for the real robot: nominal runs under dynamics the simulator does not have.

Table V's setting needs robot logs whose dynamics differ from the simulator's. Without a robot,
``shifted_nominal`` runs a scenario's nominal task on a copy of its dynamics with (a) the domain
randomization factors set to fixed values (damping, kp, kd, friction; possibly outside the DR
ranges) and (b) an unmodelled change DR never varies: all link masses and inertias scaled (a
payload / model error). Controllers are built on the nominal model first, so they keep believing
the simulator's masses, as a real robot's software would. ``shifted_logs`` adds encoder noise
and returns MCAP-ready logs with the scene to import them with.

The model is modified in place and restored afterwards: not for concurrent use of the same
scenario object in other threads.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from prism_core.engine.randomization import DRDraw
from prism_core.engine.trajectory import Trajectory
from prism_core.errors import InputError
from prism_core.logs.convert import trajectory_to_log
from prism_core.logs.model import RobotLog

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario


@dataclass(frozen=True)
class DynamicsShift:
    """Multiplicative factors of the stand-in robot's dynamics, and its encoder noise."""

    damping: float = 1.25
    kp: float = 0.9
    kd: float = 1.15
    friction: float = 0.8
    mass: float = 1.08  # every body's mass and inertia; not a DR factor: an unmodelled error
    joint_noise: float = 0.002  # rad, std of Gaussian noise on logged joint positions

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if not np.isfinite(v) or (v <= 0 and k != "joint_noise") or v < 0:
                raise InputError(f"dynamics shift '{k}' must be positive (noise: non-negative), got {v}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@contextmanager
def shifted_dynamics(scenario: Scenario, shift: DynamicsShift) -> Iterator[None]:
    """Within the block, ``scenario.model()`` has the shifted dynamics."""
    scenario.fallback()  # builds cached controllers on the nominal model before it changes
    model = scenario.model()
    plan = scenario.dr_plan()
    draw = DRDraw(seed=-1, damping=shift.damping, kp=shift.kp, kd=shift.kd, friction=shift.friction)
    saved = {f: np.array(getattr(model, f), copy=True) for f in (*plan.base, "body_mass", "body_inertia")}
    try:
        for f, values in plan.values([draw]).items():
            getattr(model, f)[:] = values[0]
        model.body_mass[:] = saved["body_mass"] * shift.mass
        model.body_inertia[:] = saved["body_inertia"] * shift.mass
        _recompute_constants(model)
        yield
    finally:
        for f, values in saved.items():
            getattr(model, f)[:] = values
        _recompute_constants(model)


def _recompute_constants(model: mujoco.MjModel) -> None:
    # MuJoCo caches mass-dependent constants in the model (e.g. dof_M0): refresh them
    mujoco.mj_setConst(model, mujoco.MjData(model))


def shifted_nominal(scenario: Scenario, seed: int, shift: DynamicsShift) -> Trajectory:
    """The scenario's nominal run for ``seed``, executed under ``shift``."""
    with shifted_dynamics(scenario, shift):
        traj = scenario.nominal(seed)
    traj.extra = {**traj.extra, "dynamics_shift": shift.to_dict()}
    return traj


def shifted_log(scenario: Scenario, seed: int, shift: DynamicsShift) -> tuple[RobotLog, dict[str, Any]]:
    """A 'real robot' log of one seed (with encoder noise) and the scene to import it with."""
    traj = shifted_nominal(scenario, seed, shift)
    log = trajectory_to_log(traj, scenario)
    if shift.joint_noise > 0:
        rng = np.random.default_rng(np.random.SeedSequence([0x5EA1, int(seed)]))
        log.states.joint_pos = log.states.joint_pos + rng.normal(
            0.0, shift.joint_noise, log.states.joint_pos.shape
        )
    scene = scenario.log_adapter().log_scene(traj)
    return log, scene
