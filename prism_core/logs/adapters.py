"""Log adapters: robot-level states <-> a scenario's physics rows.

An uploaded log records only the robot (base pose and twist, joint positions and velocities); a
scenario's state row also holds the scene (furniture mocap poses, free objects). An adapter knows
where the robot lives in the scenario's MuJoCo state and takes the rest from a ``scene`` dict.

Each scenario builds its own adapter (``Scenario.log_adapter()``) from its own modules; this
package only holds the generic machinery and knows scenarios only through ``LogScenario``, so
the dependency runs scenarios -> logs, never back.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from prism_core.engine.state_layout import state_slices
from prism_core.engine.trajectory import Trajectory
from prism_core.errors import InputError
from prism_core.logs.errors import LogFormatError
from prism_core.logs.model import PhaseMarker, RobotStates
from prism_core.logs.resample import rotate, rotate_inverse

UNLABELED = "unlabeled"  # phase of log samples before the first phase marker (or of unmarked logs)


class LogScenario(Protocol):
    """What log import and export need of a scenario (every ``Scenario`` has it)."""

    @property
    def name(self) -> str: ...

    @property
    def version(self) -> str: ...

    @property
    def phase_names(self) -> Sequence[str]: ...

    @property
    def state_spec(self) -> int: ...

    @property
    def control_decimation(self) -> int: ...

    @property
    def controller_dim(self) -> int | None: ...

    def model(self) -> mujoco.MjModel: ...

    def check_trajectory(self, traj: Trajectory) -> None: ...

    def log_adapter(self) -> LogAdapter: ...


class LogAdapter(ABC):
    """One scenario's robot as a log sees it; built by the scenario, bound to it."""

    @property
    @abstractmethod
    def has_base(self) -> bool:
        """Whether the robot has a floating base, so that its logs must carry odometry."""

    @abstractmethod
    def joint_names(self) -> list[str]:
        """The robot's joint names in the scenario's order (logs are matched to it by name)."""

    @abstractmethod
    def robot_states(self, traj: Trajectory) -> RobotStates:
        """Robot-level states (base pose/twist, joints) of every row of ``traj``."""

    @abstractmethod
    def trajectory_from_robot_states(
        self,
        states: RobotStates,
        scene: dict[str, Any],
        rate_hz: float,
        phases: Sequence[PhaseMarker] = (),
    ) -> Trajectory:
        """Physics rows from robot-level states; everything else (objects, furniture) from ``scene``."""

    def log_scene(self, traj: Trajectory) -> dict[str, Any]:
        """The ``scene`` to ship beside an exported log so that it can be imported again."""
        return dict(traj.scene)

    def check_scene(self, scene: dict[str, Any]) -> list[str]:
        """Raise InputError naming what is wrong with ``scene``, before any log is read; the notes
        to add to the import's summary. By default any scene is taken as it is."""
        return []


SceneFiller = Callable[[mujoco.MjModel, mujoco.MjData, dict[str, Any]], None]
ControllerFiller = Callable[[RobotStates], np.ndarray]


@dataclass
class MujocoRobotAdapter(LogAdapter):
    """A robot made of an optional free-joint base and named 1-DoF joints in ``scenario``'s model.

    ``fill_scene`` sets everything that is not the robot (mocap bodies, object joints) in a fresh
    MjData from the ``scene`` dict; ``controller_state`` gives the controller rows (T, C) of an
    imported log (default: zeros of the width the scenario's trajectories use, ``controller_dim``).
    """

    scenario: LogScenario
    joints: Sequence[str]
    base_joint: str | None = None
    fill_scene: SceneFiller | None = None
    controller_state: ControllerFiller | None = None
    controller_dim: int = 0

    @property
    def has_base(self) -> bool:
        return self.base_joint is not None

    def joint_names(self) -> list[str]:
        return list(self.joints)

    def _layout(self, model: mujoco.MjModel) -> tuple[int | None, int | None, np.ndarray, np.ndarray]:
        base_q = base_v = None
        if self.base_joint is not None:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, self.base_joint)
            if jid < 0 or int(model.jnt_type[jid]) != int(mujoco.mjtJoint.mjJNT_FREE):
                raise InputError(f"model has no free joint '{self.base_joint}' for the robot base")
            base_q, base_v = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
        qadr, vadr = [], []
        for name in self.joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise InputError(f"model has no joint '{name}'")
            if int(model.jnt_type[jid]) not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise InputError(f"joint '{name}' is not a hinge or slide joint")
            qadr.append(int(model.jnt_qposadr[jid]))
            vadr.append(int(model.jnt_dofadr[jid]))
        return base_q, base_v, np.asarray(qadr, dtype=int), np.asarray(vadr, dtype=int)

    def robot_states(self, traj: Trajectory) -> RobotStates:
        model = self.scenario.model()
        base_q, base_v, qadr, vadr = self._layout(model)
        data = mujoco.MjData(model)
        qpos = np.empty((len(traj), model.nq))
        qvel = np.empty((len(traj), model.nv))
        for i, row in enumerate(traj.physics):
            mujoco.mj_setState(model, data, row, traj.state_spec)
            qpos[i], qvel[i] = data.qpos, data.qvel
        jp, jv = qpos[:, qadr], qvel[:, vadr]
        if base_q is None or base_v is None:
            return RobotStates.fixed_base(traj.time, jp, jv)
        quat = qpos[:, base_q + 3 : base_q + 7]
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        # MuJoCo's free joint: linear velocity in the world frame, angular in the body frame
        lin_body = rotate_inverse(quat, qvel[:, base_v : base_v + 3])
        return RobotStates(
            traj.time, jp, jv, qpos[:, base_q : base_q + 3], quat, lin_body, qvel[:, base_v + 3 : base_v + 6]
        )

    def trajectory_from_robot_states(
        self,
        states: RobotStates,
        scene: dict[str, Any],
        rate_hz: float,
        phases: Sequence[PhaseMarker] = (),
    ) -> Trajectory:
        scenario = self.scenario
        model = scenario.model()
        base_q, base_v, qadr, vadr = self._layout(model)
        if states.joint_pos.shape[1] != len(qadr):
            raise InputError(
                f"states have {states.joint_pos.shape[1]} joints; the adapter expects {len(qadr)}"
            )
        data = mujoco.MjData(model)
        if self.fill_scene is not None:
            self.fill_scene(model, data, scene)
        size = mujoco.mj_stateSize(model, scenario.state_spec)
        base = np.empty(size)
        mujoco.mj_getState(model, data, base, scenario.state_spec)
        # every row is the scene's row with the robot's time, joints and base put in: by columns
        sl = state_slices(model, scenario.state_spec)
        physics = np.tile(base, (len(states), 1))
        if "time" in sl:
            physics[:, sl["time"]] = states.time[:, None]
        qpos, qvel = physics[:, sl["qpos"]], physics[:, sl["qvel"]]
        if base_q is not None and base_v is not None:
            qpos[:, base_q : base_q + 3] = states.base_pos
            qpos[:, base_q + 3 : base_q + 7] = states.base_quat
            qvel[:, base_v : base_v + 3] = rotate(states.base_quat, states.base_linvel)
            qvel[:, base_v + 3 : base_v + 6] = states.base_angvel
        qpos[:, qadr] = states.joint_pos
        qvel[:, vadr] = states.joint_vel
        physics[:, sl["qpos"]], physics[:, sl["qvel"]] = qpos, qvel
        if self.controller_state is not None:
            controller = np.asarray(self.controller_state(states), dtype=np.float64)
        else:
            controller = np.zeros((len(states), self.controller_dim))
        phase_names, codes = phase_codes(list(scenario.phase_names), phases, states.time)
        return Trajectory(
            scenario=scenario.name,
            scenario_version=scenario.version,
            seed=None,
            rate_hz=float(rate_hz),
            state_spec=scenario.state_spec,
            phase_names=phase_names,
            time=states.time,
            physics=physics,
            controller=controller,
            phase=codes,
            scene=dict(scene),
            source="uploaded",
        )


def phase_codes(
    scenario_phases: list[str], markers: Sequence[PhaseMarker], time: np.ndarray
) -> tuple[list[str], np.ndarray]:
    """Phase names of a trajectory (the scenario's, plus 'unlabeled' if needed) and per-sample codes."""
    unknown = sorted({m.name for m in markers} - set(scenario_phases))
    if unknown:
        raise LogFormatError(
            f"phase markers {', '.join(unknown)} are not phases of this scenario "
            f"({', '.join(scenario_phases)})"
        )
    names = list(scenario_phases)
    codes = np.full(len(time), -1, dtype=np.int16)
    for m in sorted(markers, key=lambda m: m.time):
        codes[time >= m.time - 1e-9] = names.index(m.name)
    if (codes < 0).any():
        if UNLABELED not in names:
            names.append(UNLABELED)
        codes[codes < 0] = names.index(UNLABELED)
    return names, codes


def phase_markers(traj: Trajectory) -> list[PhaseMarker]:
    """Phase changes of a trajectory as markers (an 'unlabeled' stretch gives no marker)."""
    out: list[PhaseMarker] = []
    prev = None
    for t, code in zip(traj.time, traj.phase, strict=True):
        if code != prev:
            name = traj.phase_names[int(code)]
            if name != UNLABELED:
                out.append(PhaseMarker(float(t - traj.time[0]), name))
            prev = code
    return out
