"""The G1 tasks' observation vector, read off simulator rows, and their features as ONNX nodes.

The features (``scenarios/g1_conveyor/features.py``, plus the patches of
``scenarios/g1_warehouse/features.py``) need no forward kinematics: they are the base state,
the joints, the last action, the grasp flag and planar poses (x, y, yaw) of the furniture, object
and patches in the robot's heading frame. The graph gets those poses relative to the base frame,
as perception (or the map and the robot's localisation) gives them, and brings them into the
heading frame with the base's orientation: ``p_h = R_z(ψ)ᵀ R(q) p_b`` and
``yaw_h = yaw(q ⊗ q_rel) − ψ``, ψ = yaw(q). The world yaw of ``base_quat`` cancels, so an IMU
whose heading drifts gives the same features.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prism_core.deploy.layout import Block, ObservationLayout, pose_blocks
from prism_core.deploy.ops import GraphBuilder, rotation_entries

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario

FURNITURE = ("cart", "table", "shelf")
PATCH_FAR = 10.0  # the warehouse features' FAR: a patch beyond it reads as (FAR, 0, 0)


def _things(warehouse: bool) -> list[tuple[str, str]]:
    out = [
        ("cart", "the conveyor cart (its body frame)"),
        ("table", "the table place area; an area not in use is given ≥ 20 m away"),
        ("shelf", "the shelf place area; an area not in use is given ≥ 20 m away"),
        ("object", "the object (tote) to carry, its centre"),
    ]
    if warehouse:
        from prism_core.scenarios.g1_warehouse.scene import PATCHES

        out += [(k.name, f"floor patch {k.name} ({k.what}), its centre; none: > 10 m away") for k in PATCHES]
    return out


def g1_layout(scenario: str, warehouse: bool) -> ObservationLayout:
    from prism_core.robots.g1 import constants as C

    joints = tuple(C.JOINT_NAMES)
    blocks: list[Block] = [
        Block("joint_pos", joints, "rad", "joint positions, in this order (the velocity policy's)"),
        Block("joint_vel", joints, "rad/s", "joint velocities, same order"),
        Block(
            "base_quat",
            ("w", "x", "y", "z"),
            "1",
            "pelvis orientation, unit quaternion rotating pelvis-frame vectors into a gravity-aligned "
            "world frame (only its tilt matters: the heading cancels)",
        ),
        Block("base_ang_vel", ("x", "y", "z"), "rad/s", "pelvis angular velocity in the pelvis frame"),
        Block("base_lin_vel", ("x", "y", "z"), "m/s", "pelvis linear velocity in the pelvis frame"),
        Block("base_height", ("z",), "m", "pelvis origin above the floor"),
    ]
    for thing, what in _things(warehouse):
        blocks += pose_blocks(thing, what)
    blocks += [
        Block("grasp", ("held",), "1", "1 while the object is held in the hand, else 0"),
        Block(
            "last_action",
            joints,
            "1",
            "the velocity policy's raw output of the previous period (its joint targets are "
            "default pose + ACTION_SCALE · action, rad)",
        ),
    ]
    return ObservationLayout(scenario, tuple(blocks))


def _quat_inv_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a⁻¹ ⊗ b for (N, 4) unit quaternions (w, x, y, z)."""
    aw, av = a[:, :1], -a[:, 1:]
    bw, bv = b[:, :1], b[:, 1:]
    w = aw * bw - np.sum(av * bv, axis=1, keepdims=True)
    v = aw * bv + bw * av + np.cross(av, bv)
    return np.concatenate([w, v], axis=1)


def g1_observe(
    scenario: Scenario, physics: np.ndarray, controller: np.ndarray, warehouse: bool
) -> np.ndarray:
    """The observation of simulator rows (what the robot would have known in those states)."""
    from prism_core.robots.g1 import constants as C
    from prism_core.robots.g1.policy import quat_rotate_inverse
    from prism_core.scenarios.g1_conveyor.features import FeatureMap

    fm = FeatureMap(scenario.model(), scenario.state_spec)
    physics, controller = np.atleast_2d(physics), np.atleast_2d(controller)
    n = physics.shape[0]
    qpos, qvel = physics[:, fm.qpos], physics[:, fm.qvel]
    base_p, base_q = qpos[:, 0:3], qpos[:, 3:7]
    mpos = physics[:, fm.mpos].reshape(n, -1, 3)
    mquat = physics[:, fm.mquat].reshape(n, -1, 4)
    model = scenario.model()
    poses = {k: (mpos[:, fm.mocap[k]], mquat[:, fm.mocap[k]]) for k in FURNITURE}
    poses["object"] = (qpos[:, fm.obj : fm.obj + 3], qpos[:, fm.obj + 3 : fm.obj + 7])
    if warehouse:
        from prism_core.scenarios.g1_warehouse.scene import PATCHES

        for k in PATCHES:
            i = int(model.body(k.name).mocapid[0])
            poses[k.name] = (mpos[:, i], mquat[:, i])
    cols = [
        qpos[:, fm.qadr],
        qvel[:, fm.dadr],
        base_q,
        qvel[:, 3:6],  # a free joint's angular velocity is in its body frame already
        quat_rotate_inverse(base_q, qvel[:, 0:3]),  # its linear velocity is in the world frame
        qpos[:, 2:3],
    ]
    for thing, _ in _things(warehouse):
        p, q = poses[thing]
        cols += [quat_rotate_inverse(base_q, p - base_p), _quat_inv_mul(base_q, q)]
    cols += [physics[:, fm.eq][:, fm.grasp : fm.grasp + 1], controller[:, : C.NJ]]
    return np.concatenate(cols, axis=1)


def g1_features(g: GraphBuilder, layout: ObservationLayout, obs: str, warehouse: bool) -> str:
    """ONNX nodes from the observation (N, D) to the monitor's features (N, F), float64.

    Written on whole blocks, not columns (at batch 1 a node costs about a microsecond, whatever
    its width). The base's rotation entries are quadratic forms of its quaternion: one MatMul of
    the quaternion's products. ``Tᵀ = R(q)ᵀ[:, :2] R_z(ψ)`` maps base-frame vectors to heading-frame
    x, y; positions and heading vectors of all things go through it in one batched MatMul, and one
    atan2 gives every relative yaw (the angle of the thing's heading in the robot's heading
    frame, which is ``yaw_thing − ψ`` wrapped). Passed-through and computed columns are placed in
    feature order by two 0/1 MatMuls (exact in float64)."""
    things = [t for t, _ in _things(warehouse)]
    k = len(things)
    first = layout.offset(f"{things[0]}_pos")
    assert all(layout.offset(f"{t}_pos") == first + 7 * i for i, t in enumerate(things))  # contiguous
    qa = layout.offset("base_quat")

    q = g.op("Slice", obs, g.ints([qa]), g.ints([qa + 4]), g.ints([1]))
    q = g.div(q, g.op("ReduceL2", q, axes=[1], keepdims=1))  # an estimator's q may be off unit
    # columns: R00, R10 (the heading), −R2· (gravity in the base frame), R(q)ᵀ[:, :2] row-major
    forms = rotation_entries(g, q, [0, 3, 6, 7, 8, 0, 3, 1, 4, 2, 5], 1, negate=[2, 3, 4])
    heading = g.cols(forms, 0, 2)
    cs = g.div(heading, g.op("ReduceL2", heading, axes=[1], keepdims=1))  # cos ψ, sin ψ
    rz = g.op("Reshape", g.op("MatMul", cs, g.const([[1.0, 0, 0, 1], [0, -1, 1, 0]])), g.ints([-1, 2, 2]))
    tt = g.op("MatMul", g.op("Reshape", g.cols(forms, 5, 11), g.ints([-1, 3, 2])), rz)  # (N, 3, 2)

    posq = g.op("Reshape", g.cols(obs, first, first + 7 * k), g.ints([-1, k, 7]))
    pos = g.op("Slice", posq, g.ints([0]), g.ints([3]), g.ints([2]))
    head = rotation_entries(g, g.op("Slice", posq, g.ints([3]), g.ints([7]), g.ints([2])), [0, 3, 6], 2)
    planar_xy = g.op("MatMul", g.op("Concat", pos, head, axis=1), tt)  # (N, 2K, 2): x, y heading frame
    xy = g.op("Slice", planar_xy, g.ints([0]), g.ints([k]), g.ints([1]))
    hx = g.op("Slice", planar_xy, g.ints([k, 0]), g.ints([2 * k, 1]), g.ints([1, 2]))
    hy = g.op("Slice", planar_xy, g.ints([k, 1]), g.ints([2 * k, 2]), g.ints([1, 2]))
    planar = g.op("Concat", xy, g.atan2(hy, hx), axis=2)  # (N, K, 3): x, y, yaw per thing
    dist2 = g.op("ReduceSumSquare", xy, axes=[2], keepdims=0)  # (N, K)
    if warehouse:  # a patch farther than PATCH_FAR reads as (PATCH_FAR, 0, 0)
        is_patch = g.const(np.arange(k) >= 4, np.bool_)
        far = g.op("And", g.op("Greater", dist2, g.const(PATCH_FAR**2)), is_patch)
        planar = g.where(g.op("Unsqueeze", far, g.ints([2])), g.const([PATCH_FAR, 0.0, 0.0]), planar)
    flat = g.op("Reshape", planar, g.ints([-1, 3 * k]))
    ti, si = things.index("table"), things.index("shelf")
    shelf_active = g.op("Less", g.col(dist2, si), g.col(dist2, ti))  # the nearer area is in use
    place = g.where(shelf_active, g.cols(flat, 3 * si, 3 * si + 3), g.cols(flat, 3 * ti, 3 * ti + 3))
    computed = g.concat([g.cols(forms, 2, 5), flat, place, g.op("Cast", shelf_active, to=11)])  # 11: DOUBLE
    s_obs, s_comp = _placement(layout, things, warehouse)
    return g.add(g.op("MatMul", obs, g.const(s_obs)), g.op("MatMul", computed, g.const(s_comp)))


def _placement(
    layout: ObservationLayout, things: list[str], warehouse: bool
) -> tuple[np.ndarray, np.ndarray]:
    """0/1 matrices putting observation columns and computed columns (gravity, the things' planar
    poses, the place area, its shelf flag) where the features have them."""
    src_obs: list[tuple[str, int]] = [("base_height", 0)]
    src_obs += [("base_lin_vel", i) for i in range(3)] + [("base_ang_vel", i) for i in range(3)]
    src_obs += [("joint_pos", i) for i in range(29)] + [("joint_vel", i) for i in range(29)]
    order: list[tuple[str, int]] = [
        ("obs", 0),
        *[("grav", i) for i in range(3)],
        *[("obs", 1 + i) for i in range(64)],
    ]
    order += [("thing", 3 * things.index("cart") + i) for i in range(3)]
    order += [("place", i) for i in range(3)]
    order += [("thing", 3 * things.index("object") + i) for i in range(3)]
    order += [("shelf", 0), ("obs", 65)]
    src_obs += [("grasp", 0)] + [("last_action", i) for i in range(29)]
    order += [("obs", 66 + i) for i in range(29)]
    if warehouse:
        order += [("thing", 3 * 4 + i) for i in range(3 * (len(things) - 4))]
    n_thing = 3 * len(things)
    comp_at = {"grav": 0, "thing": 3, "place": 3 + n_thing, "shelf": 6 + n_thing}
    s_obs = np.zeros((layout.size, len(order)))
    s_comp = np.zeros((7 + n_thing, len(order)))
    for col, (kind, i) in enumerate(order):
        if kind == "obs":
            block, j = src_obs[i]
            s_obs[layout.offset(block) + j, col] = 1.0
        else:
            s_comp[comp_at[kind] + i, col] = 1.0
    return s_obs, s_comp
