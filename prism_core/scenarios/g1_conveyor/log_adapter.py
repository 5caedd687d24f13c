"""Log adapter of ``g1_conveyor``: a G1 log (base + 29 joints) -> full scene states and back.

Physics row layout (A's model): qpos = pelvis free joint (7) + 29 joints + object free joint (7);
the cart, table and shelf are mocap bodies; the grasp is the weld ``grasp`` (``eq_active``).
A robot log records none of the scene, so the ``scene`` dict supplies it: furniture and object
poses and optional ``grasp_time`` / ``release_time`` (``log_scene``). Between them the object is
held: welded to the right hand at the weld's pose, its velocity that of the hand. Before the grasp
it lies where the scene puts it (or where the hand takes it); after the release it stays where it
was let go.

The controller row (the policy's last raw action) is not in a log either. It is rebuilt by
running the velocity policy along the logged states, with the command estimated from the logged
base twist (smoothed over ``COMMAND_SMOOTHING`` s), so that a replay resumes the policy in a
state consistent with the motion rather than from a zero action.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from prism_core.engine.state_layout import state_slices
from prism_core.engine.trajectory import Trajectory
from prism_core.logs.adapters import LogScenario, MujocoRobotAdapter
from prism_core.logs.model import PhaseMarker, RobotStates
from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.policy import VelocityPolicy, observation
from prism_core.scenarios.g1_conveyor.log_scene import G1Scene, parse_scene
from prism_core.scenarios.g1_conveyor.scene import FURNITURE, OBJECT_HALF, PARK, held_object_pose

COMMAND_SMOOTHING = 0.5  # s, centred moving average of the base twist used as the velocity command


def _fill_scene(model: mujoco.MjModel, data: mujoco.MjData, scene: dict[str, Any]) -> None:
    place_scene(model, data, parse_scene(scene))


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def place_scene(model: mujoco.MjModel, data: mujoco.MjData, s: G1Scene) -> None:
    """Furniture and object of ``s`` in a fresh ``data`` (the robot's joints are set per state)."""
    mujoco.mj_resetData(model, data)
    mid = {n: model.body(n).mocapid[0] for n in FURNITURE}
    for n in FURNITURE:  # the furniture a run does not use stands far away, as in the simulator
        data.mocap_pos[mid[n]] = PARK + np.array([0.0, 3.0 * mid[n], 0.0])
        data.mocap_quat[mid[n]] = (1, 0, 0, 0)
    cx, cy, cyaw = s.cart
    data.mocap_pos[mid["cart"]] = (cx, cy, s.cart_height)
    data.mocap_quat[mid["cart"]] = _yaw_quat(cyaw)
    px, py, pyaw = s.place
    data.mocap_pos[mid[s.place_kind]] = (px, py, s.place_height)
    data.mocap_quat[mid[s.place_kind]] = _yaw_quat(pyaw)
    jadr = model.jnt_qposadr[model.joint("object_free").id]
    if s.object_xy is None:  # placed at the grasp from the hand's pose, or absent: parked
        data.qpos[jadr : jadr + 3] = PARK + np.array([0.0, -3.0, 1.0])
        data.qpos[jadr + 3 : jadr + 7] = (1, 0, 0, 0)
    else:
        z = s.object_z if s.object_z is not None else s.cart_height + OBJECT_HALF[2] + 0.001
        data.qpos[jadr : jadr + 3] = (*s.object_xy, z)
        data.qpos[jadr + 3 : jadr + 7] = _yaw_quat(s.object_yaw if s.object_yaw is not None else cyaw)
    mujoco.mj_forward(model, data)


def policy_memory(policy: VelocityPolicy, states: RobotStates) -> np.ndarray:
    """The policy's last raw action before each logged state, rebuilt by running it along the log."""
    n = len(states)
    rate = 1.0 / float(np.median(np.diff(states.time))) if n > 1 else 50.0
    win = max(1, round(COMMAND_SMOOTHING * rate))
    kernel = np.ones(win) / win
    twist = np.stack([states.base_linvel[:, 0], states.base_linvel[:, 1], states.base_angvel[:, 2]], axis=1)
    command = np.stack([np.convolve(twist[:, k], kernel, mode="same") for k in range(3)], axis=1)
    jpos, jvel = states.joint_pos.copy(), states.joint_vel.copy()
    jpos[:, C.ARMS] = C.DEFAULT_POSE[C.ARMS]  # the policy never sees the scripted arms (control.py)
    jvel[:, C.ARMS] = 0.0
    # everything but the last action, for all states at once; only that part is sequential
    obs = observation(states.base_quat, states.base_angvel, command, jpos, jvel, np.zeros((n, C.NJ)))
    obs = np.ascontiguousarray(obs, dtype=np.float32)  # what VelocityPolicy feeds the session
    session, inp, outp = policy.session, policy.input_name, policy.output_name
    out = np.zeros((n, C.NJ))
    x = np.empty((1, obs.shape[1]), dtype=np.float32)
    last = np.zeros(C.NJ)
    for i in range(n):
        out[i] = last  # the row holds the action *before* its period, as run_nominal records it
        x[0] = obs[i]
        x[0, -C.NJ :] = last
        last = session.run([outp], {inp: x})[0][0].astype(np.float64)
    return out


class G1LogAdapter(MujocoRobotAdapter):
    """The G1 (floating base, 29 joints in policy order) in the conveyor scene.

    ``policy`` gives the scenario's velocity policy when an import first needs it (building it
    loads the ONNX session, which reading a log's joints does not need)."""

    def __init__(self, scenario: LogScenario, policy: Callable[[], VelocityPolicy]) -> None:
        super().__init__(
            scenario,
            joints=list(C.JOINT_NAMES),
            base_joint="floating_base_joint",
            fill_scene=_fill_scene,
            controller_state=lambda states: policy_memory(policy(), states),
            controller_dim=C.NJ,
        )

    def check_scene(self, scene: dict[str, Any]) -> list[str]:
        return parse_scene(scene).notes()

    def trajectory_from_robot_states(
        self,
        states: RobotStates,
        scene: dict[str, Any],
        rate_hz: float,
        phases: Sequence[PhaseMarker] = (),
    ) -> Trajectory:
        s = parse_scene(scene)
        traj = super().trajectory_from_robot_states(states, scene, rate_hz, phases)
        if s.grasp_time is not None:
            release = s.release_time if s.release_time is not None else np.inf
            _hold_object(self.scenario.model(), traj, s.grasp_time, release, place_before=s.object_xy is None)
        traj.extra = {**traj.extra, "controller_columns": "policy last action, rebuilt from the log"}
        return traj

    def log_scene(self, traj: Trajectory) -> dict[str, Any]:
        """The scene to ship with an exported log, as a robot team would give it: the furniture and
        object poses of the run's first state, and its grasp and release times."""
        model = self.scenario.model()
        sl = state_slices(model, traj.state_spec)
        eq = model.equality("grasp").id
        active = traj.physics[:, sl["eq_active"]][:, eq] > 0.5
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, traj.physics[0], traj.state_spec)
        jadr = model.jnt_qposadr[model.joint("object_free").id]
        w, x, y, z = data.qpos[jadr + 3 : jadr + 7]
        p = traj.scene
        scene: dict[str, Any] = {
            "cart": [float(v) for v in p["cart"]],
            "cart_height": float(p["cart_height"]),
            "place_kind": p["place_kind"],
            "place": [float(v) for v in p["place"]],
            "place_height": float(p["place_height"]),
            "object": [float(v) for v in data.qpos[jadr : jadr + 3]],
            "object_yaw": float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))),
        }
        t = traj.time - traj.time[0]
        on = np.flatnonzero(active[1:] & ~active[:-1]) + 1
        off = np.flatnonzero(~active[1:] & active[:-1]) + 1
        if active[0]:
            on = np.concatenate([[0], on])
        if on.size:
            scene["grasp_time"] = round(float(t[on[0]]), 6)
            later = off[off > on[0]]
            if later.size:
                scene["release_time"] = round(float(t[later[0]]), 6)
        return scene


def _hold_object(
    model: mujoco.MjModel, traj: Trajectory, t_grasp: float, t_release: float, *, place_before: bool
) -> None:
    """Rewrite the object part of the rows: held (welded) in [t_grasp, t_release), then left;
    ``place_before``: before the grasp it lies where the hand takes it."""
    data = mujoco.MjData(model)
    spec = traj.state_spec
    eq = model.equality("grasp").id
    relpose = model.eq_data[eq, 3:10].copy()
    jnt = model.joint("object_free").id
    qa, va = int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])
    eps = 1e-6  # event times come from the same clock as the grid, up to float rounding
    held = (traj.time >= t_grasp - eps) & (traj.time < t_release - eps)
    idx = np.flatnonzero(held)
    if idx.size == 0:
        return
    pos, quat = np.zeros((idx.size, 3)), np.zeros((idx.size, 4))
    for k, i in enumerate(idx):
        mujoco.mj_setState(model, data, traj.physics[i], spec)
        mujoco.mj_kinematics(model, data)
        pos[k], quat[k] = held_object_pose(data, relpose)
    lin = np.gradient(pos, traj.time[idx], axis=0) if idx.size > 1 else np.zeros((1, 3))
    ang = _body_angvel(quat, traj.time[idx])
    after = np.flatnonzero(traj.time >= t_release - eps)
    if place_before:
        for i in np.flatnonzero(traj.time < t_grasp - eps):
            _set_object(
                model, data, traj, i, qa, va, eq, pos[0], quat[0], np.zeros(3), np.zeros(3), active=False
            )
    for k, i in enumerate(idx):
        _set_object(model, data, traj, i, qa, va, eq, pos[k], quat[k], lin[k], ang[k], active=True)
    for i in after:  # let go where it was released, at rest
        _set_object(
            model, data, traj, i, qa, va, eq, pos[-1], quat[-1], np.zeros(3), np.zeros(3), active=False
        )


def _set_object(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    traj: Trajectory,
    i: int | np.integer[Any],
    qa: int,
    va: int,
    eq: int,
    pos: np.ndarray,
    quat: np.ndarray,
    lin: np.ndarray,
    ang: np.ndarray,
    active: bool,
) -> None:
    mujoco.mj_setState(model, data, traj.physics[i], traj.state_spec)
    data.qpos[qa : qa + 3], data.qpos[qa + 3 : qa + 7] = pos, quat
    data.qvel[va : va + 3], data.qvel[va + 3 : va + 6] = lin, ang
    data.eq_active[eq] = 1 if active else 0
    mujoco.mj_getState(model, data, traj.physics[i], traj.state_spec)


def _body_angvel(quat: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Angular velocity in the body frame (MuJoCo's free-joint convention) of a quaternion path."""
    out = np.zeros((len(quat), 3))
    for k in range(len(quat) - 1):
        dt = t[k + 1] - t[k]
        mujoco.mju_subQuat(out[k], quat[k + 1], quat[k])  # body-frame rotation vector from k to k+1
        out[k] /= dt
    if len(quat) > 1:
        out[-1] = out[-2]
    return out
