"""Gravity torques of the G1's upper body, from qpos alone, vectorized over a batch.

Scripted arms need them twice (asset README): the arm servos are too weak to hold a raised pose,
so their targets get ``+ g(q)/kp``; and the locomotion policy, which is shown the arms at their
default pose, gets a feed-forward on the waist targets equal to the arm-pose-dependent part of the
gravity torque there. The fallback controller sees only (qpos, qvel), so this is a small numpy
forward kinematics of pelvis → waist → torso → arms instead of per-rollout MjData calls.
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) w,x,y,z -> (..., 3, 3)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) about a fixed unit axis by angles (B,)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


class UpperBodyGravity:
    """Joint-space gravity torques (what the servos must add) of the waist and arm joints."""

    ROOT_CHILDREN = ("waist_yaw_link",)

    def __init__(self, model: mujoco.MjModel) -> None:
        pelvis = model.body("pelvis").id
        bodies: list[int] = []
        for b in range(model.nbody):  # bodies are stored parents first
            if b != pelvis and self._descends(model, b, model.body("waist_yaw_link").id):
                bodies.append(b)
        self.bodies = bodies
        index = {b: i for i, b in enumerate(bodies)}
        self.parent = np.array([index.get(int(model.body_parentid[b]), -1) for b in bodies])
        self.pos = model.body_pos[bodies].copy()
        self.rot = _quat_to_mat(model.body_quat[bodies])
        self.mass = model.body_mass[bodies].copy()
        self.ipos = model.body_ipos[bodies].copy()
        jnt = [int(model.body_jntadr[b]) for b in bodies]
        if any(model.body_jntnum[b] != 1 for b in bodies) or any(np.any(model.jnt_pos[j] != 0) for j in jnt):
            raise ValueError("upper-body FK expects one hinge at each body origin")
        self.axis = model.jnt_axis[jnt].copy()
        self.qadr = np.array([model.jnt_qposadr[j] for j in jnt])
        names = [model.joint(j).name for j in jnt]
        self.joint_slot = np.array([C.JOINT_NAMES.index(n) for n in names])  # policy index per body
        # subtree membership: sub[i, k] = body k is in the subtree of body i
        n = len(bodies)
        sub = np.eye(n, dtype=bool)
        for k in range(n - 1, -1, -1):
            p = self.parent[k]
            if p >= 0:
                sub[p] |= sub[k]
        self.sub = sub.astype(float)
        arm = np.isin(self.joint_slot, C.ARMS)
        self.arm_bodies = arm.astype(float)
        self.gravity = model.opt.gravity.copy()

    @staticmethod
    def _descends(model: mujoco.MjModel, b: int, root: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(model.body_parentid[b])
        return False

    def _kinematics(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World joint axes (B, n, 3), anchors (B, n, 3) and body COMs (B, n, 3)."""
        bsz = qpos.shape[0]
        n = len(self.bodies)
        root_r = _quat_to_mat(qpos[:, 3:7])
        root_p = qpos[:, 0:3]
        rs = np.empty((bsz, n, 3, 3))
        ps = np.empty((bsz, n, 3))
        for i in range(n):
            p = self.parent[i]
            pr, pp = (root_r, root_p) if p < 0 else (rs[:, p], ps[:, p])
            ps[:, i] = pp + pr @ self.pos[i]
            rs[:, i] = pr @ self.rot[i] @ _axis_angle(self.axis[i], qpos[:, self.qadr[i]])
        axes = np.einsum("bnij,nj->bni", rs, self.axis)
        coms = ps + np.einsum("bnij,nj->bni", rs, self.ipos)
        return axes, ps, coms

    def _torques(self, qpos: np.ndarray, weights: np.ndarray) -> np.ndarray:
        axes, anchors, coms = self._kinematics(qpos)
        mw = self.mass * weights
        # per joint i: subtree mass and first moment
        m_sub = self.sub @ mw  # (n,)
        mc_sub = np.einsum("ik,bkj->bij", self.sub * mw, coms)  # (B, n, 3)
        lever = mc_sub - m_sub[None, :, None] * anchors
        tau = np.einsum("bij,bij->bi", axes, np.cross(lever, self.gravity))
        return -tau  # what a servo must supply to hold the pose (like qfrc_bias at rest)

    def torques(self, qpos: np.ndarray) -> np.ndarray:
        """(B, 29) gravity-holding torques; zero on the legs; all upper-body mass counted."""
        out = np.zeros((qpos.shape[0], C.NJ))
        out[:, self.joint_slot] = self._torques(qpos, np.ones(len(self.bodies)))
        return out

    def arm_feedforward(self, qpos: np.ndarray, default_arm_qpos: np.ndarray | None = None) -> np.ndarray:
        """(B, 29) torque offsets for the scripted-arm trick.

        Arms: the full gravity torque of their own pose. Waist: the torque due to the arm masses in
        the actual arm pose minus that with the arms at the default pose.
        """
        out = np.zeros((qpos.shape[0], C.NJ))
        full = self._torques(qpos, np.ones(len(self.bodies)))
        arm_only = self._torques(qpos, self.arm_bodies)
        q_def = qpos.copy()
        arm_slots = np.isin(self.joint_slot, C.ARMS)
        q_def[:, self.qadr[arm_slots]] = C.DEFAULT_POSE[self.joint_slot[arm_slots]]
        arm_only_def = self._torques(q_def, self.arm_bodies)
        waist = np.isin(self.joint_slot, C.WAIST)
        out[:, self.joint_slot[arm_slots]] = full[:, arm_slots]
        out[:, self.joint_slot[waist]] = (arm_only - arm_only_def)[:, waist]
        return out
