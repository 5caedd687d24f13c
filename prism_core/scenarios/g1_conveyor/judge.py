"""Safe set and MRC of the G1 conveyor scenario, checked on every physics substep.

Unsafe, at the first substep where any holds (reason priority in this order):
  collision      a robot geom touches the cart, table or shelf, or the *held* object does
                 (contact sensors; the object resting on furniture while not held is fine);
  floor_contact  a robot geom other than the 14 foot capsules touches the floor;
  fell           pelvis below ``MIN_PELVIS_Z`` or pelvis tilt above ``MAX_TILT``;
  joint_limit    a joint beyond its range by more than ``LIMIT_TOL``;
  timeout        the MRC was not reached by t_max.
Safe (mrc_reached) once the robot has been at rest in the MRC for ``DWELL`` seconds: upright
(tilt < ``MRC_TILT``), both feet on the floor, every joint within ``MRC_JOINT_TOL`` of the default
pose, base speed < ``MRC_LIN_VEL`` and angular speed < ``MRC_ANG_VEL``.
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from prism_core.labels import Reason
from prism_core.robots.g1 import constants as C
from prism_core.scenarios.base import OutcomeJudge, Verdict, reason_code

MIN_PELVIS_Z = 0.5
MAX_TILT = 0.7  # rad
LIMIT_TOL = 0.05  # rad beyond the range (the limit constraint allows a little penetration)
MRC_TILT = 0.15
MRC_JOINT_TOL = 0.3
MRC_LIN_VEL = 0.08
MRC_ANG_VEL = 0.3
DWELL = 0.2

SCENE_SENSORS = ("robot_cart", "robot_table", "robot_shelf")
HELD_SENSORS = ("object_cart", "object_table", "object_shelf")

_R = {r: reason_code(r) for r in Reason}


def tilt_of(quat: np.ndarray) -> np.ndarray:
    """Angle between the pelvis z axis and the world vertical, for (..., 4) quaternions."""
    x, y = quat[..., 1], quat[..., 2]
    zz = 1 - 2 * (x * x + y * y)
    return np.arccos(np.clip(zz, -1.0, 1.0))


class G1Judge(OutcomeJudge):
    """memory = [seconds at rest in the MRC, min pelvis z, peak tilt]."""

    memory_dim: ClassVar[int] = 3
    record: ClassVar[tuple[str, ...]] = ("qpos", "qvel", "sensordata", "eq_active")

    def __init__(self, model: mujoco.MjModel) -> None:
        adr = {model.sensor(i).name: int(model.sensor_adr[i]) for i in range(model.nsensor)}
        self.scene_adr = np.array([adr[n] for n in SCENE_SENSORS])
        self.held_adr = np.array([adr[n] for n in HELD_SENSORS])
        self.floor_adr, self.lfoot_adr, self.rfoot_adr = (
            adr["robot_floor"],
            adr["lfoot_floor"],
            adr["rfoot_floor"],
        )
        self.qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in C.JOINT_NAMES])
        self.dadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in C.JOINT_NAMES])
        rng = np.array([model.jnt_range[model.joint(n).id] for n in C.JOINT_NAMES])
        self.lo, self.hi = rng[:, 0] - LIMIT_TOL, rng[:, 1] + LIMIT_TOL
        self.eq = model.equality("grasp").id
        self.dt = float(model.opt.timestep)
        self.robot_bodies = self._subtree(model, model.body("pelvis").id)
        self.scene_bodies = {model.body(n).id for n in ("cart", "table", "shelf")}
        self.object_body = model.body("object").id
        self.floor_geom = model.geom("floor").id
        self.foot_geoms = {model.geom(n).id for n in C.FOOT_GEOMS}

    @staticmethod
    def _subtree(model: mujoco.MjModel, root: int) -> set[int]:
        out = {root}
        for b in range(root + 1, model.nbody):
            if int(model.body_parentid[b]) in out:
                out.add(b)
        return out

    def begin(self, batch: int) -> np.ndarray:
        mem = np.zeros((batch, self.memory_dim))
        mem[:, 1] = np.inf
        return mem

    def judge(self, rec: dict[str, np.ndarray], t: np.ndarray, memory: np.ndarray, t_max: float) -> Verdict:
        qpos, qvel, sens = rec["qpos"], rec["qvel"], rec["sensordata"]
        held = rec["eq_active"][..., self.eq].astype(bool) if "eq_active" in rec else np.zeros(t.shape, bool)
        z = qpos[..., 2]
        tilt = tilt_of(qpos[..., 3:7])
        jpos = qpos[..., self.qadr]

        collision = (sens[..., self.scene_adr] > 0).any(-1) | (held & (sens[..., self.held_adr] > 0).any(-1))
        floor = (sens[..., self.floor_adr] - sens[..., self.lfoot_adr] - sens[..., self.rfoot_adr]) > 0
        fell = (z < MIN_PELVIS_Z) | (tilt > MAX_TILT)
        limit = ((jpos < self.lo) | (jpos > self.hi)).any(-1)

        at_rest = (
            (tilt < MRC_TILT)
            & (sens[..., self.lfoot_adr] > 0)
            & (sens[..., self.rfoot_adr] > 0)
            & (np.abs(jpos - C.DEFAULT_POSE).max(-1) < MRC_JOINT_TOL)
            & (np.linalg.norm(qvel[..., 0:3], axis=-1) < MRC_LIN_VEL)
            & (np.linalg.norm(qvel[..., 3:6], axis=-1) < MRC_ANG_VEL)
        )
        # dwell: consecutive substeps at rest, carried over from the previous period
        b, n = t.shape
        rest_time = np.empty((b, n))
        run = memory[:, 0].copy()
        for k in range(n):  # n = substeps per period (4): a tiny loop over the batch-vectorized rows
            run = np.where(at_rest[:, k], run + self.dt, 0.0)
            rest_time[:, k] = run
        mrc = rest_time >= DWELL - 1e-9

        code = np.full((b, n), -1)
        for mask, reason in (
            (mrc, Reason.MRC_REACHED),
            (limit, Reason.JOINT_LIMIT),
            (fell, Reason.FELL),
            (floor, Reason.FLOOR_CONTACT),
            (collision, Reason.COLLISION),
        ):  # later assignments win: collision has the highest priority
            code = np.where(mask, _R[reason], code)
        timeout = (t >= t_max - 1e-9) & (code < 0)
        code = np.where(timeout, _R[Reason.TIMEOUT], code)

        hit = code >= 0
        decided = hit.any(1)
        first = np.argmax(hit, axis=1)
        rows = np.arange(b)
        reason = np.where(decided, code[rows, first], -1)
        # margins up to (and including) the deciding substep
        upto = np.arange(n)[None, :] <= np.where(decided, first, n - 1)[:, None]
        memory[:, 1] = np.minimum(memory[:, 1], np.where(upto, z, np.inf).min(1))
        memory[:, 2] = np.maximum(memory[:, 2], np.where(upto, tilt, -np.inf).max(1))
        memory[:, 0] = rest_time[:, -1]
        return Verdict(
            decided=decided,
            reason=reason,
            decision_time=t[rows, first],
            margins={"min_pelvis_z": memory[:, 1].copy(), "peak_tilt": memory[:, 2].copy()},
            step=np.where(decided, first, n - 1),
        )

    def first_contact(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[str, str] | None:
        held = bool(data.eq_active[self.eq])
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            for ga, ba, gb, bb in ((g1, b1, g2, b2), (g2, b2, g1, b1)):
                robot_or_held = ba in self.robot_bodies or (held and ba == self.object_body)
                if robot_or_held and bb in self.scene_bodies:
                    return model.geom(ga).name, model.geom(gb).name
                if ba in self.robot_bodies and gb == self.floor_geom and ga not in self.foot_geoms:
                    return model.geom(ga).name, model.geom(gb).name
        return None
