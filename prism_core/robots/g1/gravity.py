"""Gravity torques of the G1's upper body, from qpos alone, through MuJoCo's own inverse dynamics.

Scripted arms need them twice (asset README): the arm servos are too weak to hold a raised pose,
so their targets get ``+ g(q)/kp``; and the locomotion policy, which is shown the arms at their
default pose, gets a feed-forward on the waist targets equal to the arm-pose-dependent part of the
gravity torque there.

The torques are ``mj_rne`` at zero velocity (the bias force is then gravity alone) on a private
model of the pelvis and everything above it, copied body by body from the caller's model: the
gravity torque at a joint depends only on the bodies it carries, so the legs, the scene and the
controller's DR never enter. The waist term is the difference of two such evaluations, the arms
as they are and at the default pose: only the arm bodies move between them, so the difference is
exactly their pose-dependent part.

A batch is evaluated in one ``mj_kinematics`` / ``mj_comPos`` / ``mj_rne`` pass over a model
holding several copies of that tree side by side (each free, each one row), so the per-row Python
of a loop over MjData calls is paid once per block. Each copy's arithmetic is its own (MuJoCo
computes a tree from its root), so a row's torques are the same bits whatever copy or block it
lands in: labels do not depend on the batch they were computed in.
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.model import as_slice

#: copies of the tree in the largest gravity model: compiling grows faster than linearly with
#: the copies (32: ~0.4 s, once per process), evaluating linearly (~2 µs a copy)
BLOCK = 32

#: the policy's joints the gravity model carries: waist then both arms (policy slots 12..28)
UPPER = np.concatenate([C.WAIST, C.ARMS])
UPPER_SLOTS = as_slice(UPPER)


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    """Bodies of ``root``'s subtree, root included, parents first (MuJoCo stores them so)."""
    out = [root]
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.append(b)
    return out


def upper_body_model(model: mujoco.MjModel, copies: int = 1) -> mujoco.MjModel:
    """``copies`` trees of the pelvis (free) and the waist-and-arms subtree of ``model``, with its
    masses, frames and hinges; no geoms, actuators or contacts. Copy t's joints are named with a
    ``#t`` suffix (none for copy 0). Raises if the subtree is not one hinge per body."""
    pelvis = model.body("pelvis").id
    upper = _subtree(model, model.body("waist_yaw_link").id)
    for b in upper:
        if model.body_jntnum[b] != 1 or model.jnt_type[model.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE:
            name = model.body(b).name
            raise ValueError(f"the G1's upper body must have one hinge per body; '{name}' has not")
    spec = mujoco.MjSpec()
    spec.option.gravity = model.opt.gravity.copy()
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT

    for t in range(copies):
        tag = f"#{t}" if t else ""
        made: dict[int, mujoco.MjsBody] = {}

        def add(parent: mujoco.MjsBody, b: int, tag: str = tag) -> mujoco.MjsBody:
            body = parent.add_body(
                name=model.body(b).name + tag, pos=model.body_pos[b], quat=model.body_quat[b]
            )
            body.explicitinertial = True
            body.mass = float(model.body_mass[b])
            body.ipos, body.iquat, body.inertia = (
                model.body_ipos[b],
                model.body_iquat[b],
                model.body_inertia[b],
            )
            return body

        made[pelvis] = add(spec.worldbody, pelvis)
        made[pelvis].add_freejoint(name="root" + tag)
        for b in upper:
            body = add(made[int(model.body_parentid[b])], b)
            made[b] = body
            j = int(model.body_jntadr[b])
            joint = body.add_joint(name=model.joint(j).name + tag, type=mujoco.mjtJoint.mjJNT_HINGE)
            joint.axis, joint.pos = model.jnt_axis[j], model.jnt_pos[j]
            joint.ref = float(model.qpos0[model.jnt_qposadr[j]])
    return spec.compile()


class _Block:
    """A gravity model of ``copies`` trees, its MjData and the views a call writes and reads."""

    def __init__(self, source: mujoco.MjModel, copies: int) -> None:
        self.model = upper_body_model(source, copies)
        self.data = mujoco.MjData(self.model)  # qvel stays zero: mj_rne's bias is gravity only
        self.qpos = self.data.qpos  # one view, kept: MjData's attribute makes a new one per access
        self.bias = np.empty(self.model.nv)
        self.copies = copies

    def evaluate(self, rows: np.ndarray) -> np.ndarray:
        """(k, nv_tree) gravity torques of k <= copies tree-qpos rows (the other copies keep
        whatever valid pose they last had: their trees are never read)."""
        k = len(rows)
        self.qpos[: rows.size] = rows.ravel()
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_rne(self.model, self.data, 0, self.bias)
        return self.bias[: k * (self.model.nv // self.copies)].reshape(k, -1)


class UpperBodyGravity:
    """Joint-space gravity torques (what the servos must add) of the waist and arm joints."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.source = model
        names = [C.JOINT_NAMES[i] for i in UPPER]
        self._blocks: dict[int, _Block] = {}
        one = self._block(1).model
        root = int(model.jnt_qposadr[model.body_jntadr[model.body("pelvis").id]])
        # a tree's qpos is [free joint 7 | the 17 hinges in tree order]; the caller's columns of each
        self.src = np.r_[root : root + 7, [model.jnt_qposadr[model.joint(n).id] for n in names]]
        dst = np.r_[0:7, [one.jnt_qposadr[one.joint(n).id] for n in names]]
        if not np.array_equal(dst, np.arange(one.nq)):
            raise ValueError("the gravity model's joints are not in the policy's order")
        dof = np.array([one.jnt_dofadr[one.joint(n).id] for n in names])
        nw = len(C.WAIST)
        self.waist_dof, self.arm_dof = as_slice(dof[:nw]), as_slice(dof[nw:])
        self.arm_qadr = as_slice(dst[7 + nw :])
        self.nq, self.nv = one.nq, one.nv
        self.default_arms = C.DEFAULT_POSE[C.ARMS]
        self.waist, self.arms = as_slice(C.WAIST), as_slice(C.ARMS)

    def _block(self, copies: int) -> _Block:
        if copies not in self._blocks:  # built on first use: most processes need one or two sizes
            self._blocks[copies] = _Block(self.source, copies)
        return self._blocks[copies]

    def _bias(self, rows: np.ndarray) -> np.ndarray:
        """(n, nv_tree) gravity torques (the bias force at zero velocity) of tree-qpos rows."""
        out = np.empty((len(rows), self.nv))
        for start in range(0, len(rows), BLOCK):
            part = rows[start : start + BLOCK]
            copies = 1 << (len(part) - 1).bit_length()  # a power of two: a handful of models
            out[start : start + len(part)] = self._block(copies).evaluate(part)
        return out

    def _rows(self, qpos: np.ndarray, copies: int = 1) -> np.ndarray:
        """(copies * B, nq_tree) tree rows, the first B from ``qpos``, the others to be filled."""
        rows = np.empty((copies * qpos.shape[0], self.nq))
        rows[: qpos.shape[0]] = qpos[:, self.src]
        return rows

    def torques(self, qpos: np.ndarray) -> np.ndarray:
        """(B, 29) gravity-holding torques; zero on the legs; all upper-body mass counted."""
        bias = self._bias(self._rows(qpos))
        out = np.zeros((qpos.shape[0], C.NJ))
        out[:, self.waist] = bias[:, self.waist_dof]
        out[:, self.arms] = bias[:, self.arm_dof]
        return out

    def arm_feedforward(self, qpos: np.ndarray) -> np.ndarray:
        """(B, 29) torque offsets for the scripted-arm trick.

        Arms: the full gravity torque of their own pose. Waist: the torque due to the arm masses in
        the actual arm pose minus that with the arms at the default pose.
        """
        out = np.zeros((qpos.shape[0], C.NJ))
        out[:, UPPER_SLOTS] = self.upper_feedforward(qpos)
        return out

    def upper_feedforward(self, qpos: np.ndarray) -> np.ndarray:
        """``arm_feedforward`` of the waist and arm joints only (policy slots 12..28), (B, 17)."""
        b = qpos.shape[0]
        rows = self._rows(qpos, 2)
        rows[b:] = rows[:b]
        rows[b:, self.arm_qadr] = self.default_arms
        bias = self._bias(rows)
        nw = len(C.WAIST)
        out = np.empty((b, len(UPPER)))
        out[:, nw:] = bias[:b, self.arm_dof]
        out[:, :nw] = bias[:b, self.waist_dof] - bias[b:, self.waist_dof]
        return out
