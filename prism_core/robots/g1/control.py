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
from prism_core.robots.g1.gravity import UpperBodyGravity
from prism_core.robots.g1.model import robot_dof_index, robot_qpos_index
from prism_core.robots.g1.policy import VelocityPolicy, action_to_target, observation


class G1Controller:
    """Maps (qpos, qvel, command, arm targets, last action) to servo targets for a batch."""

    def __init__(self, model: mujoco.MjModel, policy: VelocityPolicy | None = None) -> None:
        self.policy = policy or VelocityPolicy()
        self.qadr = robot_qpos_index(model)
        self.dadr = robot_dof_index(model)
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
        jpos = qpos[:, self.qadr].copy()
        jvel = qvel[:, self.dadr].copy()
        jpos[:, C.ARMS] = C.DEFAULT_POSE[C.ARMS]
        jvel[:, C.ARMS] = 0.0
        obs = observation(qpos[:, 3:7], qvel[:, 3:6], command, jpos, jvel, last_action)
        action = self.policy(obs)
        target = action_to_target(action)
        target[:, C.ARMS] = arm_target
        target += self.gravity.arm_feedforward(qpos) / C.KP
        return target, action
