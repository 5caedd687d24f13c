"""The nominal task of one seed: walk to the cart, pick, carry, place, walk away (plain MjData loop).

Locomotion is the pretrained velocity policy steered by a waypoint follower that respects its
command deadband (~0.4 m/s, ~0.8 rad/s): it walks at the seed's speed, turns on the spot at the
seed's turn rate, and commands zero to stop. Arms follow a scripted sequence of smoothstep moves
between per-seed joint poses. The grasp snaps the object into the right hand's weld pose and
activates the weld; the release deactivates it above the place surface.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.control import G1Controller
from prism_core.robots.g1.model import robot_actuator_index
from prism_core.scenarios.g1_conveyor.scene import SceneParams, apply_scene, arm_pose, held_object_pose

PHASES = ("Approach", "Pick", "Transfer", "Place", "Leave")
APPROACH, PICK, TRANSFER, PLACE, LEAVE = range(5)
MAX_SECONDS = 60.0
BACK_OFF_SECONDS = 1.6
STALL_PERIODS = 200  # 4 s without getting 1 cm closer


@dataclass
class Step:
    phase: int
    command: tuple[float, float, float]
    arms: np.ndarray
    event: str | None = None  # "grasp" | "release"
    #: a bump: world-frame change of the pelvis velocity (m/s), applied before the state is
    #: recorded, so the row of this period already carries it
    push: tuple[float, float, float] | None = None


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def yaw_of(qpos: np.ndarray) -> float:
    w, x, y, z = qpos[3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


class Script:
    """Yields one Step per 20 ms control period, reading the robot's pose from ``data``."""

    leave_distance = 2.5  # m walked away from the furniture in Leave

    def __init__(self, p: SceneParams, data: mujoco.MjData) -> None:
        self.p = p
        self.data = data
        self.arms = C.DEFAULT_POSE[C.ARMS].copy()

    # --- locomotion
    def speed(self) -> float:
        """Walking speed command for the current period (a per-seed constant here)."""
        return self.p.walk_speed

    def walk_to(self, phase: int, xy: np.ndarray, stop: float = 0.1) -> Iterator[Step]:
        p = self.p
        best, since = np.inf, 0
        for _ in range(int(30 / C.CONTROL_DT)):
            q = self.data.qpos
            d = xy - q[:2]
            dist = float(np.hypot(*d))
            if dist < stop:
                break
            best, since = (dist, 0) if dist < best - 0.01 else (best, since + 1)
            if since > STALL_PERIODS:  # blocked: give up on this waypoint rather than push
                break
            err = _wrap(np.arctan2(d[1], d[0]) - yaw_of(q))
            if abs(err) > 0.45:
                yield Step(phase, (0.0, 0.0, float(np.sign(err)) * p.turn_rate), self.arms)
            else:
                yield Step(phase, (self.speed(), 0.0, float(np.clip(1.5 * err, -0.7, 0.7))), self.arms)
        yield from self.wait(phase, 0.5)

    def face(self, phase: int, yaw: float, tol: float = 0.08) -> Iterator[Step]:
        for _ in range(int(10 / C.CONTROL_DT)):
            err = _wrap(yaw - yaw_of(self.data.qpos))
            if abs(err) < tol:
                break
            yield Step(phase, (0.0, 0.0, float(np.sign(err)) * self.p.turn_rate), self.arms)
        yield from self.wait(phase, 0.5)

    def back_up(self, phase: int, seconds: float) -> Iterator[Step]:
        for _ in range(int(seconds / C.CONTROL_DT)):
            yield Step(phase, (-0.5, 0.0, 0.0), self.arms)

    def wait(self, phase: int, seconds: float) -> Iterator[Step]:
        for _ in range(max(1, int(seconds / C.CONTROL_DT))):
            yield Step(phase, (0.0, 0.0, 0.0), self.arms)

    # --- arms
    def move_arms(self, phase: int, target: np.ndarray, seconds: float) -> Iterator[Step]:
        start = self.arms.copy()
        n = max(1, int(seconds / C.CONTROL_DT))
        for k in range(1, n + 1):
            self.arms = start + _smooth(k / n) * (target - start)
            yield Step(phase, (0.0, 0.0, 0.0), self.arms)

    def event(self, phase: int, name: str) -> Iterator[Step]:
        yield Step(phase, (0.0, 0.0, 0.0), self.arms, name)

    # --- the task
    def steps(self) -> Iterator[Step]:
        p = self.p
        cx, cy, cyaw = p.cart
        cdir = np.array([np.cos(cyaw), np.sin(cyaw)])
        stand = np.array([cx, cy]) - p.stand_off * cdir
        px, py, pyaw = p.place
        pdir = np.array([np.cos(pyaw), np.sin(pyaw)])
        pstand = np.array([px, py]) - p.place_stand_off * pdir
        ready, reach, carry = arm_pose(*p.ready), arm_pose(*p.reach), arm_pose(*p.carry)
        lift = reach.copy()
        lift[[0, 7]] -= 0.22  # raise both shoulders: the object comes straight up off the cart
        place = arm_pose(*p.place_reach)
        release = place.copy()
        release[[3, 10]] -= 0.1  # open the elbows a little: hands come off the object
        default = C.DEFAULT_POSE[C.ARMS]

        # Pick and Place span everything done close to the furniture: stepping in with the hands
        # raised, reaching, grasping / releasing, and backing off again
        yield from self.walk_to(APPROACH, stand - 0.6 * cdir, stop=0.15)
        yield from self.move_arms(PICK, ready, p.arm_time)
        yield from self.walk_to(PICK, stand, stop=0.1)
        yield from self.face(PICK, cyaw)
        yield from self.move_arms(PICK, reach, p.reach_time)
        yield from self.event(PICK, "grasp")
        yield from self.move_arms(PICK, lift, 0.5)  # straight away: the load makes the arms sag
        yield from self.wait(PICK, p.hold_time)
        yield from self.back_up(PICK, BACK_OFF_SECONDS)
        yield from self.move_arms(TRANSFER, carry, p.arm_time)
        yield from self.walk_to(TRANSFER, pstand - 0.6 * pdir, stop=0.15)
        yield from self.walk_to(PLACE, pstand, stop=0.1)
        yield from self.face(PLACE, pyaw)
        yield from self.move_arms(PLACE, place, p.place_time)
        yield from self.event(PLACE, "release")
        yield from self.move_arms(PLACE, release, p.hold_time)
        yield from self.back_up(PLACE, p.leave_back_time)
        yield from self.move_arms(LEAVE, default, p.arm_time)
        # walk off away from both pieces of furniture
        here = self.data.qpos[:2].copy()
        off = sum(
            (here - xy) / max(float(np.hypot(*(here - xy))), 1e-6)
            for xy in (np.array([cx, cy]), np.array([px, py]))
        )
        heading = float(np.arctan2(off[1], off[0]))
        yield from self.face(LEAVE, heading)
        away = self.leave_distance * np.array([np.cos(heading), np.sin(heading)])
        yield from self.walk_to(LEAVE, here + away, stop=0.15)


def run_nominal(
    model: mujoco.MjModel,
    controller: G1Controller,
    p: SceneParams,
    state_spec: int,
    on_period: Callable[[mujoco.MjData], None] | None = None,
    *,
    script: Callable[[SceneParams, mujoco.MjData], Script] = Script,
    setup: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    arm_load: Callable[[mujoco.MjData], np.ndarray] | None = None,
    max_seconds: float = MAX_SECONDS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(time, physics rows, controller rows, phase) at 50 Hz, the state *before* each period.

    ``script`` makes the task's Script; ``setup`` edits the initial state after the scene is
    applied; ``arm_load`` gives extra servo-target offsets (29, policy order) for the period, e.g.
    to hold a payload the robot's own gravity compensation does not know of.
    """
    data = mujoco.MjData(model)
    apply_scene(model, data, p)
    if setup is not None:
        setup(model, data)
    act = robot_actuator_index(model)
    eq = model.equality("grasp").id
    relpose = model.eq_data[eq, 3:10].copy()
    obj_adr = model.jnt_qposadr[model.joint("object_free").id]
    obj_dof = model.jnt_dofadr[model.joint("object_free").id]
    last = np.zeros((1, C.NJ))
    nstate = mujoco.mj_stateSize(model, state_spec)
    times, rows, ctrl_rows, phases = [], [], [], []
    for step in script(p, data).steps():
        if step.event == "grasp":
            pos, quat = held_object_pose(data, relpose)
            data.qpos[obj_adr : obj_adr + 3], data.qpos[obj_adr + 3 : obj_adr + 7] = pos, quat
            data.qvel[obj_dof : obj_dof + 6] = 0.0
            data.eq_active[eq] = 1
            mujoco.mj_forward(model, data)
        elif step.event == "release":
            data.eq_active[eq] = 0
        if step.push is not None:  # the whole robot, and what it holds, gets the velocity change
            data.qvel[0:3] += step.push
            if data.eq_active[eq]:
                data.qvel[obj_dof : obj_dof + 3] += step.push
        row = np.empty(nstate)
        mujoco.mj_getState(model, data, row, state_spec)
        times.append(data.time)
        rows.append(row)
        ctrl_rows.append(last[0].copy())
        phases.append(step.phase)
        target, last = controller.step(
            data.qpos[None], data.qvel[None], np.array([step.command]), step.arms[None], last
        )
        if arm_load is not None:
            target = target + arm_load(data)[None]
        data.ctrl[act] = target[0]
        mujoco.mj_step(model, data, C.DECIMATION)
        if on_period is not None:
            on_period(data)
        if data.time > max_seconds:
            break
    return np.array(times), np.array(rows), np.array(ctrl_rows), np.array(phases, dtype=np.int16)
