"""The G1 built with MjSpec matches the training setup recorded in the asset README and deploy.yaml."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import yaml
from g1_gravity_numpy import NumpyUpperBodyGravity

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.gravity import UpperBodyGravity
from prism_core.robots.g1.model import build_g1_spec, default_qpos, robot_dof_index, robot_qpos_index
from prism_core.robots.g1.policy import VelocityPolicy

pytestmark = pytest.mark.g1


def test_gains_match_deploy_yaml(g1_assets):
    deploy = yaml.safe_load((g1_assets / "policy" / "deploy.yaml").read_text())
    np.testing.assert_allclose(C.KP, deploy["stiffness"], atol=0.06)
    np.testing.assert_allclose(C.KD, deploy["damping"], atol=0.06)
    np.testing.assert_allclose(C.DEFAULT_POSE, deploy["default_joint_pos"])
    scale = np.array(deploy["actions"]["JointPositionAction"]["scale"])
    yaw = C.JOINT_NAMES.index("waist_yaw_joint")
    keep = np.arange(C.NJ) != yaw  # deploy.yaml lists 0.35 for waist yaw; training used 0.5475
    np.testing.assert_allclose(C.ACTION_SCALE[keep], scale[keep], atol=0.006)
    assert C.ACTION_SCALE[yaw] == pytest.approx(0.5475, abs=1e-3)


def test_model_structure_and_options(g1_assets):
    m = build_g1_spec(g1_assets).compile()
    assert (m.nq, m.nv, m.nu) == (36, 35, 29)
    assert m.opt.timestep == 0.005 and m.opt.iterations == 10 and m.opt.ls_iterations == 20
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert [m.joint(j).id for j in C.JOINT_NAMES] == list(range(1, 30))  # policy order = MJCF order
    for i, name in enumerate(C.JOINT_NAMES):
        a = m.actuator(name.removesuffix("_joint"))
        assert a.gainprm[0] == pytest.approx(C.KP[i]) and a.biasprm[2] == pytest.approx(-C.KD[i])
        assert a.forcerange[1] == C.EFFORT[i]
        assert m.dof_armature[m.jnt_dofadr[m.joint(name).id]] == pytest.approx(C.ARMATURE[i])
    for g in range(m.ngeom):
        name = m.geom(g).name
        if name in C.FOOT_GEOMS:
            assert (m.geom_condim[g], m.geom_priority[g], m.geom_friction[g][0]) == (3, 1, 0.6)
        elif name.endswith("_collision"):
            assert m.geom_condim[g] == 1 and m.geom_contype[g] == 1


def test_dropping_visual_meshes_keeps_dynamics(g1_assets):
    lean = build_g1_spec(g1_assets).compile()
    full = build_g1_spec(g1_assets, visual=True).compile()
    assert lean.ngeom < full.ngeom
    for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_armature"):
        np.testing.assert_array_equal(getattr(lean, f), getattr(full, f))
    runs = []
    for m in (lean, full):
        d = mujoco.MjData(m)
        d.qpos[:] = default_qpos(m)
        d.ctrl[:] = 0.2
        mujoco.mj_step(m, d, 200)
        runs.append(d.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def _poses(m: mujoco.MjModel, n: int, seed: int) -> np.ndarray:
    """Fixed random poses: joints spread around the default, base tilted anywhere, arms far out."""
    rng = np.random.default_rng(seed)
    qs = np.tile(default_qpos(m), (n, 1))
    qs[:, 0:3] += rng.normal(0, 1.0, (n, 3))
    qs[:, robot_qpos_index(m)] += rng.normal(0, 0.6, (n, C.NJ))
    quat = rng.normal(size=(n, 4))
    qs[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return qs


def test_gravity_torques_match_mujoco(g1_assets):
    m = build_g1_spec(g1_assets).compile()
    d = mujoco.MjData(m)
    dadr = robot_dof_index(m)
    qs = _poses(m, 4, 1)
    ref = []
    for q in qs:
        d.qpos[:], d.qvel[:] = q, 0
        mujoco.mj_forward(m, d)
        ref.append(d.qfrc_bias[dadr].copy())
    tau = UpperBodyGravity(m).torques(qs)
    np.testing.assert_allclose(tau[:, 12:], np.array(ref)[:, 12:], atol=1e-9)
    assert np.all(tau[:, :12] == 0)


@pytest.mark.parametrize("scene", ["g1", "g1_conveyor", "g1_warehouse"])
def test_mj_rne_gravity_matches_the_numpy_kinematics_it_replaced(g1_assets, scene):
    """The feed-forward through mj_rne equals the numpy FK of scenario versions <= 3 / 1 (the
    arms' own torque and the waist's arm-pose-dependent part), in the robot's model and the
    scenes' (whose furniture, object and patches must not enter)."""
    if scene == "g1":
        m = build_g1_spec(g1_assets).compile()
    else:
        from prism_core.scenarios import get_scenario

        m = get_scenario(scene).model()
    qs = _poses(m, 40, 2)  # 80 tree rows: blocks of 32, 32 and 16 copies
    qs[0] = default_qpos(m)  # at the default pose the waist term vanishes
    new, old = UpperBodyGravity(m), NumpyUpperBodyGravity(m)
    ff = new.arm_feedforward(qs)
    np.testing.assert_allclose(ff, old.arm_feedforward(qs), rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.torques(qs), old.torques(qs), rtol=0, atol=1e-9)
    assert np.abs(ff[:, C.ARMS]).max() > 1.0 and np.abs(ff[1:, C.WAIST]).max() > 1.0  # not vacuous
    np.testing.assert_allclose(ff[0, C.WAIST], 0.0, atol=1e-12)
    assert np.all(ff[:, C.LEG] == 0)
    # one row at a time, the whole batch, and the batch in another order agree bit for bit,
    # whatever copy of the tree and block a row lands in (a label must not depend on its slot)
    rows = np.concatenate([new.arm_feedforward(q[None]) for q in qs])
    np.testing.assert_array_equal(rows, ff)
    order = np.random.default_rng(5).permutation(len(qs))[:23]
    np.testing.assert_array_equal(new.arm_feedforward(qs[order]), ff[order])


def test_gravity_model_refuses_an_upper_body_it_cannot_copy(g1_assets):
    spec = build_g1_spec(g1_assets)
    hand = spec.body("right_wrist_yaw_link").add_body(name="payload", pos=[0.1, 0, 0])
    hand.add_geom(size=[0.02, 0, 0], mass=0.5)
    with pytest.raises(ValueError, match="one hinge per body; 'payload'"):
        UpperBodyGravity(spec.compile())


def test_policy_is_batched_and_rowwise_identical(g1_assets):
    pol = VelocityPolicy(g1_assets / "policy" / "policy.onnx")
    obs = np.random.default_rng(0).normal(0, 0.3, (7, C.OBS_DIM))
    batched = pol(obs)
    assert batched.shape == (7, C.NJ)
    rows = np.concatenate([pol(obs[i : i + 1]) for i in range(7)])
    np.testing.assert_allclose(batched, rows, atol=1e-5)


def test_corrupted_policy_file_is_an_asset_error(tmp_path):
    from prism_core.errors import AssetError

    bad = tmp_path / "policy.onnx"
    bad.write_bytes(b"not an onnx graph")
    with pytest.raises(AssetError, match="cannot load the G1 policy"):
        VelocityPolicy(bad)
    with pytest.raises(AssetError):
        VelocityPolicy(tmp_path / "missing.onnx")
