"""The G1's upper-body gravity torques as prism computed them up to g1_conveyor version 3 and
g1_warehouse version 1: a numpy forward kinematics of pelvis -> waist -> torso -> arms, vectorized
over a batch. Kept here only as the reference ``prism_core.robots.g1.gravity`` (``mj_rne``) must
reproduce (tests/test_g1_model.py); nothing in prism_core uses it.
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


def _cross(a: np.ndarray, g: np.ndarray) -> np.ndarray:
    """a × g for (..., 3) arrays and a constant vector (np.cross is slow on small arrays)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    return np.stack([ay * g[2] - az * g[1], az * g[0] - ax * g[2], ax * g[1] - ay * g[0]], -1)


class NumpyUpperBodyGravity:
    """Joint-space gravity torques (what the servos must add) of the waist and arm joints."""

    def __init__(self, model: mujoco.MjModel) -> None:
        pelvis = model.body("pelvis").id
        bodies: list[int] = []
        for b in range(model.nbody):  # bodies are stored parents first
            if b != pelvis and self._descends(model, b, model.body("waist_yaw_link").id):
                bodies.append(b)

        def depth_of(b: int) -> int:
            d = 0
            while int(model.body_parentid[b]) != pelvis:
                b, d = int(model.body_parentid[b]), d + 1
            return d

        # depth-major order: each depth is a contiguous block (left and right arm side by side)
        bodies.sort(key=lambda b: (depth_of(b), b))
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
        a = self.axis
        zero = np.zeros(len(bodies))
        self.k1 = np.stack(
            [
                np.stack([zero, -a[:, 2], a[:, 1]], -1),
                np.stack([a[:, 2], zero, -a[:, 0]], -1),
                np.stack([-a[:, 1], a[:, 0], zero], -1),
            ],
            -2,
        )
        self.k2 = self.k1 @ self.k1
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
        depth = np.zeros(len(bodies), dtype=int)
        for i, par in enumerate(self.parent):
            depth[i] = 0 if par < 0 else depth[par] + 1
        self.levels = []
        for lv in range(depth.max() + 1):
            idx = np.flatnonzero(depth == lv)
            par = self.parent[idx]
            block = slice(int(idx[0]), int(idx[-1]) + 1)
            if par[0] < 0:
                pblock = None
            elif np.all(par == par[0]):
                pblock = slice(int(par[0]), int(par[0]) + 1)  # one parent, broadcast
            else:
                pblock = slice(int(par[0]), int(par[-1]) + 1)
                assert np.array_equal(par, np.arange(pblock.start, pblock.stop))
            self.levels.append((block, pblock))
        self.axis_ipos = np.stack([self.axis, self.ipos], -1)  # (n, 3, 2): one matmul for both
        self.torso = bodies.index(model.body("torso_link").id)
        # arm masses' first moment in the torso frame with the arms at the default pose
        q = model.qpos0.copy()
        q[3:7] = (1, 0, 0, 0)
        q[self.qadr] = C.DEFAULT_POSE[self.joint_slot]
        _, ps, coms, rs = self._kinematics(q[None])
        arm_mc = np.einsum("n,nj->j", self.mass * self.arm_bodies, coms[0])
        self.arm_mass = float((self.mass * self.arm_bodies).sum())
        self.arm_com_torso = rs[0, self.torso].T @ (arm_mc / self.arm_mass - ps[0, self.torso])

    @staticmethod
    def _descends(model: mujoco.MjModel, b: int, root: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(model.body_parentid[b])
        return False

    def _kinematics(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World joint axes, joint anchors (= body origins), body COMs (B, n, 3), rotations (B, n, 3, 3)."""
        bsz = qpos.shape[0]
        n = len(self.bodies)
        rs = np.empty((bsz, n, 3, 3))
        ps = np.empty((bsz, n, 3))
        q = qpos[:, self.qadr]
        s, c = np.sin(q)[:, :, None, None], np.cos(q)[:, :, None, None]
        joint_rot = np.eye(3) + s * self.k1 + (1 - c) * self.k2  # (B, n, 3, 3)
        # [rotation | offset] of each body relative to its parent, (B, n, 3, 4)
        local = np.concatenate(
            [self.rot @ joint_rot, np.broadcast_to(self.pos[:, :, None], (bsz, n, 3, 1))], -1
        )
        root_r = _quat_to_mat(qpos[:, 3:7])[:, None]
        root_p = qpos[:, None, 0:3]
        for block, pblock in self.levels:  # one depth at a time: both arms in parallel
            if pblock is None:
                pr, pp = root_r, root_p
            else:
                pr, pp = rs[:, pblock], ps[:, pblock]
            out = pr @ local[:, block]
            rs[:, block] = out[..., :3]
            ps[:, block] = pp + out[..., 3]
        both = rs @ self.axis_ipos
        axes = both[..., 0]
        coms = ps + both[..., 1]
        return axes, ps, coms, rs

    @staticmethod
    def _joint_torques(
        axes: np.ndarray, anchors: np.ndarray, m_sub: np.ndarray, mc_sub: np.ndarray, gravity: np.ndarray
    ) -> np.ndarray:
        lever = mc_sub - m_sub[..., None] * anchors
        torques: np.ndarray = -np.einsum("bij,bij->bi", axes, _cross(lever, gravity))
        return torques

    def _torques(self, qpos: np.ndarray, weights: np.ndarray) -> np.ndarray:
        axes, anchors, coms, _ = self._kinematics(qpos)
        mw = self.mass * weights
        mc_sub = (self.sub * mw) @ coms
        return self._joint_torques(axes, anchors, self.sub @ mw, mc_sub, self.gravity)

    def torques(self, qpos: np.ndarray) -> np.ndarray:
        """(B, 29) gravity-holding torques; zero on the legs; all upper-body mass counted."""
        out = np.zeros((qpos.shape[0], C.NJ))
        out[:, self.joint_slot] = self._torques(qpos, np.ones(len(self.bodies)))
        return out

    def arm_feedforward(self, qpos: np.ndarray) -> np.ndarray:
        """(B, 29) torque offsets for the scripted-arm trick, from one FK pass.

        Arms: the full gravity torque of their own pose. Waist: the torque due to the arm masses in
        the actual arm pose minus that with the arms at the default pose.
        """
        bsz = qpos.shape[0]
        axes, anchors, coms, rs = self._kinematics(qpos)
        mw = self.mass
        mc = coms * mw[:, None]
        mc_sub = self.sub @ mc
        full = self._joint_torques(axes, anchors, self.sub @ mw, mc_sub, self.gravity)
        waist = np.isin(self.joint_slot, C.WAIST)
        arm = ~waist
        arm_mc = self.arm_bodies @ mc  # every arm body is below each waist joint
        def_mc = self.arm_mass * (anchors[:, self.torso] + rs[:, self.torso] @ self.arm_com_torso)
        w_axes = axes[:, waist]
        waist_tau = -np.einsum("bij,bij->bi", w_axes, _cross((arm_mc - def_mc)[:, None], self.gravity))
        out = np.zeros((bsz, C.NJ))
        out[:, self.joint_slot[arm]] = full[:, arm]
        out[:, self.joint_slot[waist]] = waist_tau
        return out
