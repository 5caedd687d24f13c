"""One 50 Hz control period of the G1: locomotion policy for legs and waist, scripted arms.

The asset README records what keeps the robot balanced with scripted arms: show the policy the
arm joints at their default pose (zero position and velocity error), add the arm-pose-dependent
gravity torque to the waist targets, and add gravity compensation to the arm targets. Everything
is (B, ...) numpy; one policy call serves the whole batch.
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.gravity import UPPER, UPPER_SLOTS, UpperBodyGravity
from prism_core.robots.g1.model import as_slice, robot_dof_index, robot_qpos_index
from prism_core.robots.g1.policy import VelocityPolicy, projected_gravity

# observation layout (policy.observation): angular velocity, gravity, command, joint pos, joint vel,
# last action; the arms' columns of joint pos / vel are the policy's "arms at default" (zero)
_ARMS = as_slice(C.ARMS)
_JPOS, _JVEL = slice(9, 9 + C.NJ), slice(9 + C.NJ, 9 + 2 * C.NJ)
_JPOS_ARMS = as_slice(9 + C.ARMS)
_JVEL_ARMS = as_slice(9 + C.NJ + C.ARMS)
_LAST = slice(9 + 2 * C.NJ, C.OBS_DIM)
# the feed-forward is zero on the legs: only the waist and arm targets get it
_UPPER = UPPER_SLOTS
_KP_UPPER = C.KP[UPPER]


class G1Controller:
    """Maps (qpos, qvel, command, arm targets, last action) to servo targets for a batch."""

    def __init__(self, model: mujoco.MjModel, policy: VelocityPolicy | None = None) -> None:
        self.policy = policy or VelocityPolicy()
        self.qadr = robot_qpos_index(model)
        self.dadr = robot_dof_index(model)
        self._qcols, self._vcols = as_slice(self.qadr), as_slice(self.dadr)
        self.gravity = UpperBodyGravity(model)

    def step(
        self,
        qpos: np.ndarray,
        qvel: np.ndarray,
        command: np.ndarray,
        arm_target: np.ndarray,
        last_action: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Servo targets (B, 29) in policy order and the new raw action (B, 29).

        ``arm_target`` (B, 14) is the scripted pose of both arms (left then right).
        """
        b = qpos.shape[0]
        # written straight into the float32 input the policy runs on; each value is rounded
        # from float64 once, as policy.observation(...).astype(float32) rounds it
        obs = np.empty((b, C.OBS_DIM), dtype=np.float32)
        obs[:, 0:3] = qvel[:, 3:6]
        obs[:, 3:6] = projected_gravity(qpos[:, 3:7])
        obs[:, 6:9] = command
        obs[:, _JPOS] = qpos[:, self._qcols] - C.DEFAULT_POSE
        obs[:, _JVEL] = qvel[:, self._vcols]
        obs[:, _JPOS_ARMS] = 0.0
        obs[:, _JVEL_ARMS] = 0.0
        obs[:, _LAST] = last_action
        action = self.policy(obs)
        target: np.ndarray = C.DEFAULT_POSE + C.ACTION_SCALE * action
        target[:, _ARMS] = arm_target
        target[:, _UPPER] += self.gravity.upper_feedforward(qpos) / _KP_UPPER
        return target, action
