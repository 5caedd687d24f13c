"""Gravity torques of the G1's upper body, from qpos alone, through MuJoCo's own inverse dynamics.

Scripted arms need them twice (asset README): the arm servos are too weak to hold a raised pose,
so their targets get ``+ g(q)/kp``; and the locomotion policy, which is shown the arms at their
default pose, gets a feed-forward on the waist targets equal to the arm-pose-dependent part of the
gravity torque there.

The torques are ``mj_rne`` at zero velocity (the bias force is then gravity alone) on a private
model of the pelvis and everything above it, copied body by body from the caller's model: the
gravity torque at a joint depends only on the bodies it carries, so the legs, the scene and the
controller's DR never enter, and the small model keeps the per-row calls at a few microseconds.
The waist term is the difference of two such calls, the arms as they are and at the default pose:
only the arm bodies move between them, so the difference is exactly their pose-dependent part.
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.model import as_slice

#: the policy's joints the gravity model carries: waist then both arms (policy slots 12..28)
UPPER = np.concatenate([C.WAIST, C.ARMS])


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    """Bodies of ``root``'s subtree, root included, parents first (MuJoCo stores them so)."""
    out = [root]
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.append(b)
    return out


def upper_body_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """The pelvis (free) and the waist-and-arms subtree of ``model``, with its masses, frames and
    hinges; no geoms, actuators or contacts. Raises if the subtree is not one hinge per body."""
    pelvis = model.body("pelvis").id
    spec = mujoco.MjSpec()
    spec.option.gravity = model.opt.gravity.copy()
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    made: dict[int, mujoco.MjsBody] = {}

    def add(parent: mujoco.MjsBody, b: int) -> mujoco.MjsBody:
        body = parent.add_body(name=model.body(b).name, pos=model.body_pos[b], quat=model.body_quat[b])
        body.explicitinertial = True
        body.mass = float(model.body_mass[b])
        body.ipos, body.iquat, body.inertia = model.body_ipos[b], model.body_iquat[b], model.body_inertia[b]
        return body

    made[pelvis] = add(spec.worldbody, pelvis)
    made[pelvis].add_freejoint()
    for b in _subtree(model, model.body("waist_yaw_link").id):
        body = add(made[int(model.body_parentid[b])], b)
        made[b] = body
        if model.body_jntnum[b] != 1 or model.jnt_type[model.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE:
            name = model.body(b).name
            raise ValueError(f"the G1's upper body must have one hinge per body; '{name}' has not")
        j = int(model.body_jntadr[b])
        joint = body.add_joint(name=model.joint(j).name, type=mujoco.mjtJoint.mjJNT_HINGE)
        joint.axis, joint.pos = model.jnt_axis[j], model.jnt_pos[j]
        joint.ref = float(model.qpos0[model.jnt_qposadr[j]])
    return spec.compile()


class UpperBodyGravity:
    """Joint-space gravity torques (what the servos must add) of the waist and arm joints."""

    def __init__(self, model: mujoco.MjModel) -> None:
        names = [C.JOINT_NAMES[i] for i in UPPER]
        self.model = upper_body_model(model)
        self.data = mujoco.MjData(self.model)  # qvel stays zero: mj_rne's bias is gravity only
        self._qpos = self.data.qpos  # one view, kept: MjData's attribute makes a new one per access
        root = int(model.jnt_qposadr[model.body_jntadr[model.body("pelvis").id]])
        # gravity-model qpos column <- caller's qpos column: the free joint's 7, then the hinges
        self.src = np.r_[root : root + 7, [model.jnt_qposadr[model.joint(n).id] for n in names]]
        self.dst = np.r_[0:7, [self.model.jnt_qposadr[self.model.joint(n).id] for n in names]]
        dof = np.array([self.model.jnt_dofadr[self.model.joint(n).id] for n in names])
        nw = len(C.WAIST)
        self.waist_dof, self.arm_dof = as_slice(dof[:nw]), as_slice(dof[nw:])
        self.arm_qadr = as_slice(self.dst[7 + nw :])
        self.default_arms = C.DEFAULT_POSE[C.ARMS]
        self.waist, self.arms = as_slice(C.WAIST), as_slice(C.ARMS)

    def _bias(self, rows: np.ndarray) -> np.ndarray:
        """(n, nv) gravity torques (the bias force at zero velocity) of each gravity-model qpos row."""
        m, d, qpos = self.model, self.data, self._qpos
        kinematics, com_pos, rne = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_rne
        bias = np.empty((len(rows), m.nv))
        for row, out in zip(rows, bias, strict=True):
            qpos[:] = row
            kinematics(m, d)
            com_pos(m, d)
            rne(m, d, 0, out)
        return bias

    def _rows(self, qpos: np.ndarray, copies: int = 1) -> np.ndarray:
        """(copies * B, nq) gravity-model rows, the first B from ``qpos``, the others to be filled."""
        rows = np.zeros((copies * qpos.shape[0], self.model.nq))
        rows[: qpos.shape[0], self.dst] = qpos[:, self.src]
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
        b = qpos.shape[0]
        rows = self._rows(qpos, 2)
        rows[b:] = rows[:b]
        rows[b:, self.arm_qadr] = self.default_arms
        bias = self._bias(rows)
        out = np.zeros((b, C.NJ))
        out[:, self.arms] = bias[:b, self.arm_dof]
        out[:, self.waist] = bias[:b, self.waist_dof] - bias[b:, self.waist_dof]
        return out
