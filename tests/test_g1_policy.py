"""The pretrained velocity policy on the MjSpec-built G1: stands and walks without falling."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.control import G1Controller
from prism_core.robots.g1.model import build_g1_spec, default_qpos, robot_actuator_index

pytestmark = pytest.mark.g1


def _run(g1_assets, vx: float, seconds: float, arms: np.ndarray | None = None):
    m = build_g1_spec(g1_assets).compile()
    d = mujoco.MjData(m)
    ctl = G1Controller(m)
    act = robot_actuator_index(m)
    d.qpos[:] = default_qpos(m)
    mujoco.mj_forward(m, d)
    last = np.zeros((1, C.NJ))
    arm = C.DEFAULT_POSE[C.ARMS] if arms is None else arms
    heights, vels = [], []
    for _ in range(int(seconds / C.CONTROL_DT)):
        target, last = ctl.step(d.qpos[None], d.qvel[None], np.array([[vx, 0, 0]]), arm[None], last)
        d.ctrl[act] = target[0]
        mujoco.mj_step(m, d, C.DECIMATION)
        heights.append(d.qpos[2])
        vels.append(d.qvel[0])
    return d, np.array(heights), np.array(vels)


def test_stands_ten_seconds_at_zero_command(g1_assets):
    d, heights, _ = _run(g1_assets, 0.0, 10.0)
    assert heights.min() > 0.7
    assert np.linalg.norm(d.qpos[:2]) < 0.05  # stays on the spot


def test_walks_ten_seconds_at_half_a_metre_per_second(g1_assets):
    d, heights, vels = _run(g1_assets, 0.5, 10.0)
    assert heights.min() > 0.7
    assert 0.3 < vels[-100:].mean() < 0.6  # ~0.44 m/s steady state
    assert d.qpos[0] > 3.0


def test_walks_with_scripted_raised_arms(g1_assets):
    arms = C.DEFAULT_POSE[C.ARMS].copy()
    arms[[0, 7]] = -0.9  # both shoulders pitched forward
    d, heights, _ = _run(g1_assets, 0.5, 6.0, arms)
    assert heights.min() > 0.7 and d.qpos[0] > 1.5
    shoulder = d.qpos[7 + C.JOINT_NAMES.index("left_shoulder_pitch_joint")]
    assert shoulder == pytest.approx(-0.9, abs=0.08)  # gravity compensation holds the pose


def test_controller_step_is_the_documented_observation_policy_and_feedforward(g1_assets):
    """The period's fast path (observation written into the policy's float32 input, slices for
    the joint blocks) gives what the documented pieces give composed by hand, bit for bit."""
    from prism_core.robots.g1.policy import action_to_target, observation, quat_rotate_inverse

    m = build_g1_spec(g1_assets).compile()
    ctl = G1Controller(m)
    rng = np.random.default_rng(3)
    b = 5
    qpos = np.tile(default_qpos(m), (b, 1))
    qpos[:, 7:] += rng.normal(0, 0.3, (b, C.NJ))
    quat = rng.normal(size=(b, 4))
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qvel = rng.normal(0, 0.5, (b, m.nv))
    command = rng.normal(0, 0.5, (b, 3))
    arms, last = rng.normal(0, 0.5, (b, 14)), rng.normal(0, 0.5, (b, C.NJ))
    target, action = ctl.step(qpos, qvel, command, arms, last)

    jpos, jvel = qpos[:, 7:].copy(), qvel[:, 6:].copy()
    jpos[:, C.ARMS], jvel[:, C.ARMS] = C.DEFAULT_POSE[C.ARMS], 0.0  # the arms shown at default
    obs = observation(qpos[:, 3:7], qvel[:, 3:6], command, jpos, jvel, last)
    np.testing.assert_allclose(
        obs[:, 3:6], quat_rotate_inverse(qpos[:, 3:7], np.tile([0.0, 0.0, -1.0], (b, 1))), atol=1e-15
    )
    ref_action = ctl.policy(obs)
    ref = action_to_target(ref_action)
    ref[:, C.ARMS] = arms
    ref += ctl.gravity.arm_feedforward(qpos) / C.KP
    np.testing.assert_array_equal(action, ref_action)
    np.testing.assert_array_equal(target, ref)
