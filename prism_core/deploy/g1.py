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
from prism_core.deploy.ops import GraphBuilder, normalize_quat, rotation_entries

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
        Block("last_action", joints, "rad", "the velocity policy's raw output of the previous period"),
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

    Written on whole blocks rather than columns (batch-1 latency is per node): R(q) of the base
    from quadratic forms in one MatMul; every thing's position and heading vector rotated by it
    in one batched MatMul; one atan2 for all yaws."""
    things = [t for t, _ in _things(warehouse)]
    k = len(things)
    idx = {n: layout.offset(n) for n in ("base_quat", "base_height", "base_lin_vel", "base_ang_vel", "grasp")}
    first = layout.offset(f"{things[0]}_pos")
    assert all(layout.offset(f"{t}_pos") == first + 7 * i for i, t in enumerate(things))  # contiguous

    def gather(cols: list[int]) -> str:
        return g.op("Gather", obs, g.ints(cols), axis=1)

    q = normalize_quat(g, g.cols(obs, idx["base_quat"], idx["base_quat"] + 4))
    rt = g.op("Reshape", rotation_entries(g, q, [0, 3, 6, 1, 4, 7, 2, 5, 8], 1), g.ints([-1, 3, 3]))  # R(q)ᵀ
    grav = g.op("Neg", rotation_entries(g, q, [6, 7, 8], 1))  # R(q)ᵀ (0, 0, −1): minus R's last row

    # per thing: position, and the heading vector R(q_rel) e_x (quadratic forms too: q_rel's scale cancels)
    pos = g.op("Reshape", gather([first + 7 * i + j for i in range(k) for j in range(3)]), g.ints([-1, k, 3]))
    qrel = g.op(
        "Reshape", gather([first + 7 * i + 3 + j for i in range(k) for j in range(4)]), g.ints([-1, k, 4])
    )
    head = rotation_entries(g, qrel, [0, 3, 6], 2)  # (N, K, 3): first column of R(q_rel)
    world = g.op("MatMul", g.op("Concat", pos, head, axis=1), rt)  # (N, 2K, 3): R(q) v, all at once
    d = g.op("Slice", world, g.ints([0, 0]), g.ints([k, 2]), g.ints([1, 2]))  # (N, K, 2): Δx, Δy world
    e = g.op("Slice", world, g.ints([k, 0]), g.ints([2 * k, 2]), g.ints([1, 2]))  # heading, world

    # base yaw ψ = atan2(R10, R00), as yaw_of reads it; the things' yaws; one atan2 for all
    r00_r10 = rotation_entries(g, q, [0, 3], 1)  # (N, 2)
    e_flat = g.op("Reshape", e, g.ints([-1, 2 * k]))  # x0, y0, x1, y1, ...
    num = g.concat([g.col(r00_r10, 1), g.op("Gather", e_flat, g.ints(list(range(1, 2 * k, 2))), axis=1)])
    den = g.concat([g.col(r00_r10, 0), g.op("Gather", e_flat, g.ints(list(range(0, 2 * k, 2))), axis=1)])
    yaws = g.atan2(num, den)  # (N, 1 + K)
    psi = g.col(yaws, 0)
    rel_yaw = g.wrap_angle(g.sub(g.cols(yaws, 1, 1 + k), psi))  # (N, K)

    # into the heading frame: [x_h, y_h] = [Δx, Δy] [[c, −s], [s, c]], c, s = cos ψ, sin ψ
    r = g.hypot(g.col(r00_r10, 0), g.col(r00_r10, 1))
    c, s = g.div(g.col(r00_r10, 0), r), g.div(g.col(r00_r10, 1), r)
    rot = g.op("Reshape", g.concat([c, g.op("Neg", s), s, c]), g.ints([-1, 1, 2, 2]))
    xy = g.op("MatMul", g.op("Unsqueeze", d, g.ints([2])), rot)  # (N, K, 1, 2)
    xy = g.op("Reshape", xy, g.ints([-1, k, 2]))
    planar = g.op("Concat", xy, g.op("Unsqueeze", rel_yaw, g.ints([2])), axis=2)  # (N, K, 3)
    dist2 = g.op("ReduceSum", g.mul(xy, xy), g.ints([2]), keepdims=0)  # (N, K)
    flat = g.op("Reshape", planar, g.ints([-1, 3 * k]))

    def planar_of(thing: str) -> str:
        i = things.index(thing)
        return g.cols(flat, 3 * i, 3 * i + 3)

    shelf_active = g.op(
        "Less", g.col(dist2, things.index("shelf")), g.col(dist2, things.index("table"))
    )  # the nearer place area is the one in use
    place = g.where(shelf_active, planar_of("shelf"), planar_of("table"))
    jp = layout.offset("joint_pos")
    la = layout.offset("last_action")
    cols = [
        gather([idx["base_height"]]),
        grav,
        gather(
            [
                *range(idx["base_lin_vel"], idx["base_lin_vel"] + 3),
                *range(idx["base_ang_vel"], idx["base_ang_vel"] + 3),
            ]
        ),
        g.cols(obs, jp, jp + 2 * 29),  # joint positions then velocities, as the features
        planar_of("cart"),
        place,
        planar_of("object"),
        g.op("Cast", shelf_active, to=11),  # 11: DOUBLE
        gather([idx["grasp"], *range(la, la + 29)]),
    ]
    if warehouse:
        n_p = k - 4
        patches = g.op("Reshape", g.cols(flat, 12, 3 * k), g.ints([-1, n_p, 3]))
        far = g.op("Greater", g.cols(dist2, 4, k), g.const(PATCH_FAR**2))
        parked = g.where(g.op("Unsqueeze", far, g.ints([2])), g.const([PATCH_FAR, 0.0, 0.0]), patches)
        cols.append(g.op("Reshape", parked, g.ints([-1, 3 * n_p])))
    return g.concat(cols)
