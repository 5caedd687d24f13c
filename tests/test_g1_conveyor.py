"""Scenario g1_conveyor: scene, nominal task, fallback + judge on single plain-MjData rollouts."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from prism_core.engine.labels import REASONS, Reason
from prism_core.engine.trajectory import Trajectory
from prism_core.robots.g1 import constants as C
from prism_core.scenarios import get_scenario
from prism_core.scenarios.g1_conveyor.judge import DWELL, G1Judge

pytestmark = pytest.mark.g1


@pytest.fixture(scope="module")
def sc(g1_assets):
    return get_scenario("g1_conveyor")


@pytest.fixture(scope="module")
def traj(sc):
    return sc.nominal(3)


def rollout(sc, row: np.ndarray, crow: np.ndarray):
    """One fallback rollout with a plain MjData loop: (reason, decision time, first contact)."""
    m = sc.model()
    fb, jd = sc.fallback(), sc.judge()
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, row, sc.state_spec)
    mujoco.mj_forward(m, d)
    mem, jmem, t = fb.begin(row[None], crow[None]), jd.begin(1), 0.0
    verdict = None  # kept from the period it is reached in (a joint limit runs on past it)
    while True:
        d.ctrl[:] = fb.control(d.qpos[None].copy(), d.qvel[None].copy(), np.array([t]), mem)[0]
        rec: dict[str, list] = {k: [] for k in jd.record}
        ts = []
        for _ in range(sc.control_decimation):
            mujoco.mj_step(m, d)
            mujoco.mj_forward(m, d)  # sensors of the state after the substep
            for k in jd.record:
                rec[k].append(getattr(d, k).copy())
            t += m.opt.timestep
            ts.append(t)
        v = jd.judge({k: np.array(x)[None] for k, x in rec.items()}, np.array([ts]), jmem, sc.t_max)
        if verdict is None and (v.decided[0] or v.pending[0]):
            verdict = REASONS[int(v.reason[0])], float(v.decision_time[0]), jd.first_contact(m, d)
        if v.decided[0]:
            return verdict


def test_nominal_has_every_phase_in_order(sc, traj):
    assert traj.rate_hz == 50.0 and np.allclose(np.diff(traj.time), 0.02)
    order = [p for i, p in enumerate(traj.phase) if i == 0 or p != traj.phase[i - 1]]
    assert order == [0, 1, 2, 3, 4]
    assert traj.phase_names == ["Approach", "Pick", "Transfer", "Place", "Leave"]
    sc.check_trajectory(traj)
    assert traj.controller.shape == (len(traj), C.NJ)


def test_nominal_carries_the_object_to_the_place_area(sc, traj):
    m = sc.model()
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, traj.physics[-1], sc.state_spec)
    mujoco.mj_forward(m, d)
    obj = d.body("object").xpos
    place = d.body(traj.scene["place_kind"]).xpos
    assert np.hypot(*(obj[:2] - place[:2])) < 0.5  # on the table / shelf, not on the floor
    assert obj[2] > traj.scene["place_height"]
    assert d.qpos[2] > 0.7  # still standing at the end


def test_seeds_give_distinct_scenes(sc):
    a, b = sc.scene(0).to_dict(), sc.scene(1).to_dict()
    assert a["cart"] != b["cart"] and a["reach"] != b["reach"] and a["walk_speed"] != b["walk_speed"]
    assert sc.scene(5).to_dict() == sc.scene(5).to_dict()


def test_trajectory_roundtrip(sc, traj, tmp_path):
    back = Trajectory.load(traj.save(tmp_path / "t.npz"))
    np.testing.assert_array_equal(back.physics, traj.physics)
    assert back.scene == traj.scene


def test_features_and_joint_names(sc, traj):
    f = sc.features(traj.physics[::50], traj.controller[::50])
    assert f.shape == (len(traj.physics[::50]), len(sc.feature_names()))
    assert np.isfinite(f).all()
    names = sc.feature_names()
    assert f[0, names.index("base_z")] == pytest.approx(traj.physics[0, 3])
    assert sc.log_adapter().joint_names() == list(C.JOINT_NAMES) and len(sc.log_adapter().joint_names()) == 29
    held = f[:, names.index("object_held")]
    assert held.max() == 1.0 and held.min() == 0.0


def test_stop_while_walking_in_the_open_is_safe(sc, traj):
    i = int(np.flatnonzero(traj.phase == 0)[40])  # early Approach: walking, arms down, far from all
    reason, t, _ = rollout(sc, traj.physics[i], traj.controller[i])
    assert reason is Reason.MRC_REACHED and t < sc.t_max


def test_stop_with_hands_over_the_cart_collides(sc, traj):
    pick = np.flatnonzero(traj.phase == 1)
    i = int(pick[len(pick) // 2])
    reason, _, contact = rollout(sc, traj.physics[i], traj.controller[i])
    assert reason is Reason.COLLISION
    assert contact is not None and any(n.startswith("cart") for n in contact)


def test_rollouts_are_deterministic(sc, traj):
    i = int(np.flatnonzero(traj.phase == 3)[0])
    assert rollout(sc, traj.physics[i], traj.controller[i]) == rollout(
        sc, traj.physics[i], traj.controller[i]
    )


# --- judge predicates on constructed records


def _rec(judge: G1Judge, model: mujoco.MjModel, n: int = 4):
    """Records of a robot standing at rest in the default pose, both feet down, nothing touching."""
    d = mujoco.MjData(model)
    from prism_core.robots.g1.model import default_qpos

    d.qpos[:] = default_qpos(model)
    qpos = np.repeat(d.qpos[None, None], n, 1)
    qvel = np.zeros((1, n, model.nv))
    sens = np.zeros((1, n, model.nsensor))
    sens[..., judge.lfoot_adr[0]] = sens[..., judge.rfoot_adr[0]] = 7
    sens[..., judge.ground_adr[0]] = 14
    eq = np.zeros((1, n, model.neq), np.uint8)
    return {"qpos": qpos, "qvel": qvel, "sensordata": sens, "eq_active": eq}


def _judge_once(sc, rec, t0=0.02, memory=None):
    """One period judged; t0 = 0.02 s: the second period, so contacts are not the trigger's own."""
    jd = sc.judge()
    n = rec["qpos"].shape[1]
    t = t0 + 0.005 * np.arange(1, n + 1)[None]
    mem = jd.begin(1) if memory is None else memory
    v = jd.judge(rec, t, mem, sc.t_max)
    return (REASONS[int(v.reason[0])] if v.decided[0] else None), v, mem


def test_judge_each_unsafe_reason(sc):
    jd, m = sc.judge(), sc.model()
    adr = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)}

    rec = _rec(jd, m)
    rec["sensordata"][0, 2:, adr["robot_table"]] = 1
    reason, v, _ = _judge_once(sc, rec)
    assert reason is Reason.COLLISION and v.step[0] == 2

    rec = _rec(jd, m)
    rec["sensordata"][0, 1:, adr["object_cart"]] = 1  # object on the cart while not held: fine
    assert _judge_once(sc, rec)[0] is None
    rec["eq_active"][0, 1:, 0] = 1  # ... but a held object touching the cart is a collision
    assert _judge_once(sc, rec)[0] is Reason.COLLISION

    rec = _rec(jd, m)
    rec["sensordata"][0, 3, adr["robot_floor"]] += 1  # a knee on the floor
    assert _judge_once(sc, rec)[0] is Reason.FLOOR_CONTACT

    rec = _rec(jd, m)
    rec["qpos"][0, 1:, 2] = 0.3
    assert _judge_once(sc, rec)[0] is Reason.FELL

    rec = _rec(jd, m)
    knee = m.jnt_qposadr[m.joint("left_knee_joint").id]
    rec["qpos"][0, :, knee] = m.jnt_range[m.joint("left_knee_joint").id][1] + 0.2
    reason, v, _ = _judge_once(sc, rec)  # a joint limit is a verdict the rollout runs on past
    assert reason is None and v.pending[0] and REASONS[int(v.reason[0])] is Reason.JOINT_LIMIT


def test_a_contact_in_the_trigger_state_is_the_task_s_own(sc):
    jd, m = sc.judge(), sc.model()
    adr = {m.sensor(i).name: int(m.sensor_adr[i]) for i in range(m.nsensor)}
    rec = _rec(jd, m)
    rec["sensordata"][0, :, adr["robot_cart"]] = 1  # touching from the first substep on
    assert _judge_once(sc, rec, t0=0.0)[0] is Reason.NOMINAL_CONTACT
    assert _judge_once(sc, rec, t0=0.02)[0] is Reason.COLLISION
    rec = _rec(jd, m)
    rec["sensordata"][0, 1:, adr["robot_cart"]] = 1  # touching only after the fallback acted
    assert _judge_once(sc, rec, t0=0.0)[0] is Reason.COLLISION


def test_joint_limit_runs_on_until_it_falls_or_rests(sc):
    jd, m = sc.judge(), sc.model()
    knee = m.jnt_qposadr[m.joint("left_knee_joint").id]
    past = _rec(jd, m)
    past["qpos"][0, :2, knee] = m.jnt_range[m.joint("left_knee_joint").id][1] + 0.2

    mem = jd.begin(1)
    reason, v, mem = _judge_once(sc, past, t0=0.0, memory=mem)
    assert reason is None and v.pending[0] and v.step[0] == 0
    falling = _rec(jd, m)
    falling["qpos"][0, 2:, 2] = 0.3
    reason, v, mem = _judge_once(sc, falling, t0=0.02, memory=mem)
    assert reason is Reason.JOINT_LIMIT and v.margins["fell_after"][0] == 1.0
    assert v.margins["min_pelvis_z"][0] == pytest.approx(0.3)

    mem = jd.begin(1)
    _judge_once(sc, past, t0=0.0, memory=mem)
    periods, reason = 1, None
    while reason is None:  # standing at rest afterwards: recovered once the dwell is over
        reason, v, mem = _judge_once(sc, _rec(jd, m), t0=0.02 * periods, memory=mem)
        periods += 1
    assert reason is Reason.JOINT_LIMIT and v.margins["fell_after"][0] == 0.0
    assert np.isnan(_judge_once(sc, _rec(jd, m))[1].margins["fell_after"][0])  # no run-on, no margin


def test_judge_mrc_needs_the_dwell_and_timeout_at_t_max(sc):
    jd, m = sc.judge(), sc.model()
    rec = _rec(jd, m)
    mem = jd.begin(1)
    periods = 0
    reason = None
    while reason is None:
        reason, v, mem = _judge_once(sc, rec, t0=0.02 * periods, memory=mem)
        periods += 1
    assert reason is Reason.MRC_REACHED
    assert v.decision_time[0] == pytest.approx(DWELL, abs=0.006)

    moving = _rec(jd, m)
    moving["qvel"][..., 0] = 0.3  # never at rest
    reason, _, _ = _judge_once(sc, moving, t0=sc.t_max - 0.01)
    assert reason is Reason.TIMEOUT


def test_first_contact_names_the_geoms(sc):
    m = sc.model()
    d = mujoco.MjData(m)
    from prism_core.robots.g1.model import default_qpos

    d.qpos[:] = default_qpos(m)
    mujoco.mj_forward(m, d)
    hand = d.geom("right_hand_collision").xpos.copy()
    cart = m.body("cart").mocapid[0]
    d.mocap_pos[cart] = hand + np.array([-0.3, 0, 0.02])  # cart top plate just above the hand
    mujoco.mj_forward(m, d)
    assert sc.judge().first_contact(m, d) is not None
    assert "cart_top" in sc.judge().first_contact(m, d)


def _constructed(sc, edit) -> tuple[np.ndarray, np.ndarray]:
    """A trigger row of seed 0's scene at its start, edited by ``edit(model, data)``."""
    from prism_core.scenarios.g1_conveyor.scene import apply_scene

    m = sc.model()
    d = mujoco.MjData(m)
    apply_scene(m, d, sc.scene(0))
    edit(m, d)
    mujoco.mj_forward(m, d)
    row = np.empty(mujoco.mj_stateSize(m, sc.state_spec))
    mujoco.mj_getState(m, d, row, sc.state_spec)
    return row, np.zeros(C.NJ)


def test_constructed_fallen_robot_is_unsafe(sc):
    def lying(m, d):
        d.qpos[2] = 0.12
        d.qpos[3:7] = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0)  # on its side

    reason, t, contact = rollout(sc, *_constructed(sc, lying))
    assert reason in (Reason.FLOOR_CONTACT, Reason.FELL) and t <= 0.02
    if reason is Reason.FLOOR_CONTACT:
        assert contact is not None and contact[1] == "floor" and contact[0] not in C.FOOT_GEOMS


def test_constructed_joint_beyond_its_limit_is_unsafe(sc):
    def bent(m, d):
        j = m.joint("left_elbow_joint")
        d.qpos[m.jnt_qposadr[j.id]] = m.jnt_range[j.id][1] + 0.3

    reason, t, _ = rollout(sc, *_constructed(sc, bent))
    assert reason is Reason.JOINT_LIMIT and t <= 0.02


def test_constructed_robot_inside_the_cart_is_a_nominal_contact(sc):
    """The trigger state itself touches the cart: the fallback never had a chance (not a collision)."""

    def into_cart(m, d):
        cart = m.body("cart").mocapid[0]
        d.qpos[0:2] = d.mocap_pos[cart][:2] + 0.1 * np.array(
            [np.cos(sc.scene(0).cart[2]), np.sin(sc.scene(0).cart[2])]
        )

    reason, t, contact = rollout(sc, *_constructed(sc, into_cart))
    assert reason is Reason.NOMINAL_CONTACT and t <= 0.005 and any(n.startswith("cart") for n in contact)


def test_constructed_standing_robot_reaches_the_mrc(sc):
    reason, t, contact = rollout(sc, *_constructed(sc, lambda m, d: None))
    assert reason is Reason.MRC_REACHED and contact is None and t < 1.0


def test_controller_rows_of_the_wrong_width_are_refused(sc, traj):
    from prism_core.errors import InputError

    bad = Trajectory(**{**traj.__dict__, "controller": traj.controller[:, :5]})
    with pytest.raises(InputError, match="controller rows have 5 values"):
        sc.check_trajectory(bad)


def test_labels_name_the_offence_and_its_severity(sc):
    from prism_core.engine.labeling import label_states
    from prism_core.engine.randomization import DRDraw

    def hand_on_cart(m, d):  # the cart's top plate pressing 2 mm onto the right hand, from above
        for joint, q in (("right_shoulder_pitch_joint", -1.3), ("right_elbow_joint", 0.2)):  # arm forward
            d.qpos[m.jnt_qposadr[m.joint(joint).id]] = q
        mujoco.mj_kinematics(m, d)
        g = m.geom("right_hand_collision")
        hand, radius = d.geom(g.id).xpos.copy(), float(m.geom_size[g.id][0])
        d.mocap_pos[m.body("cart").mocapid[0]] = hand + np.array([-0.05, 0.0, radius + 0.04 - 0.002])

    def knee_past_stop(m, d):
        j = m.joint("left_knee_joint").id
        d.qpos[m.jnt_qposadr[j]] = m.jnt_range[j][1] + 0.15

    rows = [_constructed(sc, edit) for edit in (hand_on_cart, knee_past_stop)]
    touching, bent = label_states(
        sc, np.array([r for r, _ in rows]), np.array([c for _, c in rows]), [DRDraw(seed=1), DRDraw(seed=2)]
    )
    assert touching.reason is Reason.NOMINAL_CONTACT and touching.steps == 1
    assert touching.contact == ("right_hand_collision", "cart_top") and touching.margins["contact_force"] > 0
    assert 0 < touching.margins["contact_depth"] < 0.05 and touching.fell_after is None
    assert bent.reason is Reason.JOINT_LIMIT and bent.steps == 1
    assert bent.contact == ("left_knee_joint", "range")
    assert bent.margins["limit_excess"] == pytest.approx(0.15, abs=0.05)
    assert bent.fell_after is not None  # it ran on to see what the limit led to
    assert bent.failure == ("balance" if bent.fell_after else "other")
