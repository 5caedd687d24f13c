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
