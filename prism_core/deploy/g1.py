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
from prism_core.deploy.ops import (
    GraphBuilder,
    normalize_quat,
    quat_mul,
    quat_parts,
    rotate,
    yaw_of,
    yaw_terms,
)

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


def g1_observe(scenario: Scenario, physics: np.ndarray, controller: np.ndarray, warehouse: bool) -> np.ndarray:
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
    """ONNX nodes from the observation (N, D) to the monitor's features (N, F), float64."""

    def block(name: str) -> str:
        return g.cols(obs, *layout.span(name))

    q = quat_parts(g, normalize_quat(g, block("base_quat")))
    # gravity in the pelvis frame: R(q)ᵀ (0, 0, −1) = R(q⁻¹) (0, 0, −1)
    q_inv = (q[0], g.op("Neg", q[1]), g.op("Neg", q[2]), g.op("Neg", q[3]))
    zero = g.mul(q[0], g.const(0.0))  # an (N, 1) column of zeros
    grav = rotate(g, q_inv, (zero, zero, g.sub(zero, g.const(1.0))))
    # the heading frame as relative_pose builds it: cos ψ and sin ψ of ψ = yaw(q) = atan2(num, den)
    num, den = yaw_terms(g, q)
    psi = g.atan2(num, den)
    r = g.hypot(num, den)
    c, s = g.div(den, r), g.div(num, r)

    def planar(thing: str) -> tuple[str, str, str]:
        p = block(f"{thing}_pos")
        d = rotate(g, q, (g.col(p, 0), g.col(p, 1), g.col(p, 2)))  # p_thing − p_base, world frame
        x_h = g.add(g.mul(c, d[0]), g.mul(s, d[1]))
        y_h = g.sub(g.mul(c, d[1]), g.mul(s, d[0]))
        yaw_world = yaw_of(g, quat_mul(g, q, quat_parts(g, block(f"{thing}_quat"))))
        return x_h, y_h, g.wrap_angle(g.sub(yaw_world, psi))

    cart, table, shelf, obj = (planar(t) for t in ("cart", "table", "shelf", "object"))
    shelf_active = g.op("Less", g.hypot(shelf[0], shelf[1]), g.hypot(table[0], table[1]))
    place = [g.where(shelf_active, s, t) for s, t in zip(shelf, table, strict=True)]
    cols = [
        block("base_height"),
        *grav,
        block("base_lin_vel"),
        block("base_ang_vel"),
        block("joint_pos"),
        block("joint_vel"),
        *cart,
        *place,
        *obj,
        g.op("Cast", shelf_active, to=11),  # 11: DOUBLE
        block("grasp"),
        block("last_action"),
    ]
    if warehouse:
        from prism_core.scenarios.g1_warehouse.scene import PATCHES

        for k in PATCHES:
            x, y, yaw = planar(k.name)
            far = g.op("Greater", g.hypot(x, y), g.const(PATCH_FAR))
            cols += [
                g.where(far, g.const(PATCH_FAR), x),
                g.where(far, g.const(0.0), y),
                g.where(far, g.const(0.0), yaw),
            ]
    return g.concat(cols)
