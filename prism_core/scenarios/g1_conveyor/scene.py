"""The conveyor-cart scene around the G1, and its per-seed randomization.

One model serves every seed. The cart, the table and the shelf are mocap bodies (their poses are
part of the integration state) whose geoms collide with the robot and the object but not with the
floor (collision bits), so furniture may be raised or sunk per seed. A furniture body's frame sits
at the middle of the front edge of its working surface, x pointing away from the robot. The object
is a free body; the grasp is a weld equality between it and the right hand (``eq_active`` is state).
The place area of a seed is either the table or the shelf; the other is parked far away.

Contact sensors (``data="found"``) let the judge read every safety contact from ``sensordata``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.model import build_g1_spec, default_qpos, robot_qpos_index

FURNITURE_BITS = (4, 1)  # touches robot geoms (bit 1) and accepts the object; not the floor
OBJECT_BITS = (8, 4 | 2)  # rests on furniture and floor; never collides with the robot
OBJECT_HALF = np.array([0.05, 0.085, 0.05])
OBJECT_MASS = 0.25
PARK = np.array([50.0, 50.0, 0.0])
FURNITURE = ("cart", "table", "shelf")

# (name, kind1, name1, kind2, name2): what the judge needs, each a count of touching geom pairs
CONTACT_SENSORS: tuple[tuple[str, str, str, str, str], ...] = (
    ("robot_cart", "subtree", "pelvis", "body", "cart"),
    ("robot_table", "subtree", "pelvis", "body", "table"),
    ("robot_shelf", "subtree", "pelvis", "body", "shelf"),
    ("object_cart", "body", "object", "body", "cart"),
    ("object_table", "body", "object", "body", "table"),
    ("object_shelf", "body", "object", "body", "shelf"),
    ("robot_floor", "subtree", "pelvis", "geom", "floor"),
    ("lfoot_floor", "body", "left_ankle_roll_link", "geom", "floor"),
    ("rfoot_floor", "body", "right_ankle_roll_link", "geom", "floor"),
)
SENSOR_OBJECTS = {
    "subtree": mujoco.mjtObj.mjOBJ_XBODY,
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
}


def _box(
    body: mujoco.MjsBody,
    name: str,
    half: tuple[float, float, float],
    pos: tuple[float, float, float],
    rgba: tuple[float, float, float, float],
) -> None:
    g = body.add_geom()
    g.name, g.type, g.size, g.pos, g.rgba = name, mujoco.mjtGeom.mjGEOM_BOX, list(half), list(pos), list(rgba)
    g.contype, g.conaffinity = FURNITURE_BITS
    g.condim = 3


def _add_cart(world: mujoco.MjsBody) -> None:
    b = world.add_body(name="cart", mocap=True)
    grey = (0.45, 0.5, 0.55, 1)
    _box(b, "cart_top", (0.3, 0.4, 0.02), (0.3, 0, -0.02), grey)
    # the carriage under the top is set back so the robot's feet fit under the edge
    _box(b, "cart_body", (0.2, 0.35, 0.5), (0.35, 0, -0.54), (0.3, 0.3, 0.35, 1))
    _box(b, "cart_rail", (0.3, 0.02, 0.03), (0.3, 0.38, 0.03), grey)  # side rails of the pallet
    _box(b, "cart_rail_r", (0.3, 0.02, 0.03), (0.3, -0.38, 0.03), grey)


def _add_table(world: mujoco.MjsBody) -> None:
    b = world.add_body(name="table", mocap=True)
    wood = (0.6, 0.45, 0.3, 1)
    _box(b, "table_top", (0.3, 0.5, 0.02), (0.3, 0, -0.02), wood)
    for i, (x, y) in enumerate(((0.05, 0.45), (0.05, -0.45), (0.55, 0.45), (0.55, -0.45))):
        _box(b, f"table_leg{i}", (0.025, 0.025, 0.5), (x, y, -0.52), wood)


def _add_shelf(world: mujoco.MjsBody) -> None:
    b = world.add_body(name="shelf", mocap=True)
    c = (0.55, 0.55, 0.6, 1)
    _box(b, "shelf_board", (0.2, 0.45, 0.015), (0.2, 0, -0.015), c)
    _box(b, "shelf_upper", (0.2, 0.45, 0.015), (0.2, 0, SHELF_GAP + 0.015), c)
    _box(b, "shelf_back", (0.015, 0.45, 0.6), (0.4, 0, 0.0), c)
    _box(b, "shelf_side_l", (0.2, 0.015, 0.6), (0.2, 0.465, 0.0), c)
    _box(b, "shelf_side_r", (0.2, 0.015, 0.6), (0.2, -0.465, 0.0), c)


def build_scene_spec(asset_dir: Path | None = None, visual: bool = False) -> mujoco.MjSpec:
    spec = build_g1_spec(asset_dir, visual=visual)
    world = spec.worldbody
    _add_cart(world)
    _add_table(world)
    _add_shelf(world)
    obj = world.add_body(name="object", pos=[PARK[0], PARK[1], 1.0])
    obj.add_freejoint(name="object_free")
    g = obj.add_geom()
    g.name, g.type, g.size, g.mass = "object_geom", mujoco.mjtGeom.mjGEOM_BOX, list(OBJECT_HALF), OBJECT_MASS
    g.rgba = [0.9, 0.5, 0.1, 1]
    g.contype, g.conaffinity = OBJECT_BITS
    g.condim = 3
    eq = spec.add_equality()
    eq.name, eq.type, eq.objtype = "grasp", mujoco.mjtEq.mjEQ_WELD, mujoco.mjtObj.mjOBJ_BODY
    eq.name1, eq.name2 = "right_wrist_yaw_link", "object"
    eq.active = False
    _set_grasp_relpose(spec)
    for name, k1, n1, k2, n2 in CONTACT_SENSORS:
        s = spec.add_sensor()
        s.name, s.type = name, mujoco.mjtSensor.mjSENS_CONTACT
        s.objtype, s.objname, s.reftype, s.refname = SENSOR_OBJECTS[k1], n1, SENSOR_OBJECTS[k2], n2
        s.intprm = [1, 0, 1]  # data = found (number of contacts), no reduction, one slot
    return spec


REFERENCE_REACH = (-0.75, 1.1)


def _set_grasp_relpose(spec: mujoco.MjSpec) -> None:
    """Object pose in the right-hand frame when held: centred between the palms of a reference
    reach, level. A weld's relpose is a model constant, so every seed grasps with this one."""
    model = spec.compile()
    kin = Kinematics(model)
    sp, el = REFERENCE_REACH
    arms = arm_pose(sp, el, fit_roll(kin, sp, el, GRIP_GAP))
    centre, _ = kin.grasp_pose(arms)
    hand = kin.data.body("right_wrist_yaw_link")
    rel_pos = hand.xmat.reshape(3, 3).T @ (centre - hand.xpos)
    rel_quat = np.zeros(4)
    mujoco.mju_negQuat(rel_quat, hand.xquat)  # object is level and aligned with the robot
    eq = spec.equality("grasp")
    data = np.zeros(12)
    data[3:6], data[6:10], data[10] = rel_pos, rel_quat, 1.0
    eq.data = data


def held_object_pose(data: mujoco.MjData, relpose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World pose of the object when welded to the right hand with ``relpose`` (eq_data[3:10])."""
    hand = data.body("right_wrist_yaw_link")
    pos = hand.xpos + hand.xmat.reshape(3, 3) @ relpose[0:3]
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, hand.xquat, relpose[3:7])
    return pos, quat


# ----------------------------------------------------------------------------------------------
# arm poses and forward kinematics for scene generation


def arm_pose(shoulder_pitch: float, elbow: float, roll: float, wrist_pitch: float = 0.0) -> np.ndarray:
    """(14,) symmetric arm pose: left arm then right arm in policy order."""
    left = np.array([shoulder_pitch, roll, 0.0, elbow, 0.0, wrist_pitch, 0.0])
    right = left * np.array([1, -1, -1, 1, -1, 1, -1])
    return np.concatenate([left, right])


class Kinematics:
    """Palm and hand poses of the robot standing at the origin (pelvis at default height)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.qadr = robot_qpos_index(model)
        self.standing = default_qpos(model)  # once: it looks up 29 joints by name
        self._grid: tuple[np.ndarray, np.ndarray] | None = None

    def palms(self, arms: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self.data
        d.qpos[:] = self.standing
        q = C.DEFAULT_POSE.copy()
        q[C.ARMS] = arms
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        hand = d.body("right_wrist_yaw_link")
        return (
            d.site("left_palm").xpos.copy(),
            d.site("right_palm").xpos.copy(),
            hand.xmat.reshape(3, 3).copy(),
        )

    def grasp_pose(self, arms: np.ndarray) -> tuple[np.ndarray, float]:
        """Object centre between the palms (robot frame at the origin) and the palm gap."""
        left, right, _ = self.palms(arms)
        return (left + right) / 2, float(left[1] - right[1])

    def fit(self, x: float, z: float) -> tuple[float, float, float]:
        """(shoulder pitch, elbow, roll) putting the grasp centre nearest (x, z), palms GRIP_GAP apart."""
        if self._grid is None:
            sps, els = np.meshgrid(np.linspace(-1.6, -0.2, 36), np.linspace(0.3, 2.0, 36))
            params = np.stack([sps.ravel(), els.ravel()], 1)
            xz = np.array([self.grasp_pose(arm_pose(sp, el, 0.05))[0][[0, 2]] for sp, el in params])
            self._grid = (params, xz)
        params, xz = self._grid
        sp, el = params[np.argmin(np.sum((xz - (x, z)) ** 2, axis=1))]
        return float(sp), float(el), fit_roll(self, float(sp), float(el), GRIP_GAP)


def fit_roll(kin: Kinematics, sp: float, el: float, gap: float) -> float:
    """Shoulder roll that makes the palms ``gap`` apart for this reach (coarse 1-D search)."""
    rolls = np.linspace(-0.25, 0.35, 25)
    gaps = np.array([kin.grasp_pose(arm_pose(sp, el, r))[1] for r in rolls])
    return float(rolls[np.argmin(np.abs(gaps - gap))])


GRIP_GAP = 2 * (OBJECT_HALF[1] + 0.03)


SHELF_GAP = 0.24  # lower board top to upper board bottom
# the loaded hands sag a little below their unloaded pose: grasp and release that much higher
GRASP_CLEARANCE = 0.015
RELEASE_CLEARANCE = 0.02


@dataclass
class SceneParams:
    """Everything a seed randomizes (stored in the trajectory's ``scene``). Arm poses are
    (shoulder pitch, elbow, shoulder roll) of a symmetric two-handed pose."""

    seed: int
    start: tuple[float, float, float]  # x, y, yaw
    cart: tuple[float, float, float]  # front-edge x, y, yaw
    cart_height: float
    object_xy_setback: tuple[float, float]  # object centre behind the edge, lateral offset
    place_kind: str  # "table" | "shelf"
    place: tuple[float, float, float]
    place_height: float
    walk_speed: float
    turn_rate: float
    ready: tuple[float, float, float]  # hands raised over the cart height while approaching
    reach: tuple[float, float, float]
    carry: tuple[float, float, float]
    place_reach: tuple[float, float, float]
    stand_off: float  # pelvis to furniture edge when picking
    place_stand_off: float
    reach_time: float
    place_time: float
    hold_time: float
    arm_time: float
    leave_back_time: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-shaped (tuples as lists), so it survives the trajectory file unchanged."""
        shaped: dict[str, Any] = json.loads(json.dumps(asdict(self)))
        return shaped


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def sample_scene(seed: int, kin: Kinematics) -> SceneParams:
    """A random but feasible scene: arm poses are fitted to the sampled furniture heights."""
    rng = np.random.default_rng(np.random.SeedSequence([0x6C31, int(seed)]))
    u = rng.uniform
    start = (u(-0.3, 0.3), u(-0.3, 0.3), u(-0.4, 0.4))
    half_z = float(OBJECT_HALF[2])
    cart_height = u(0.74, 0.9)
    obj_z = cart_height + half_z + GRASP_CLEARANCE
    reach = kin.fit(u(0.36, 0.42), obj_z)
    obj_c, _ = kin.grasp_pose(arm_pose(*reach))
    cart_height = float(obj_c[2] - half_z - GRASP_CLEARANCE)  # follow the fitted pose
    ready = kin.fit(u(0.34, 0.4), obj_c[2] + u(0.12, 0.2))

    place_kind = "shelf" if u() < 0.4 else "table"
    if place_kind == "shelf":  # low enough that the carried object clears the cart yet fits between boards
        low = max(0.62, float(obj_c[2]) - 0.12)
        place_height = u(low, max(low, 0.8) + 0.03)
    else:
        place_height = u(0.74, 0.9)
    place_reach = kin.fit(u(0.36, 0.44), place_height + half_z + RELEASE_CLEARANCE)
    pobj, _ = kin.grasp_pose(arm_pose(*place_reach))
    place_height = float(pobj[2] - half_z - RELEASE_CLEARANCE)
    if place_kind == "shelf":  # carried between the shelf boards, but still above the cart top
        carry_z = max(place_height + half_z + u(0.06, 0.09), obj_c[2] + 0.03)
    else:
        carry_z = max(place_height, cart_height) + half_z + u(0.1, 0.18)
    carry = kin.fit(u(0.34, 0.4), carry_z)

    setback, lateral = u(0.09, 0.16), u(-0.05, 0.05)
    stand_off = float(obj_c[0] - setback)
    dist, bearing = u(2.8, 3.8), start[2] + u(-0.35, 0.35)
    cart_yaw = bearing + u(-0.3, 0.3)
    stand = np.array(start[:2]) + dist * np.array([np.cos(bearing), np.sin(bearing)])
    edge = stand + stand_off * np.array([np.cos(cart_yaw), np.sin(cart_yaw)])
    edge -= lateral * np.array([-np.sin(cart_yaw), np.cos(cart_yaw)])

    place_stand_off = float(pobj[0] - u(0.1, 0.18))
    turn = rng.choice([-1.0, 1.0]) * u(1.4, 2.3)  # the place area is beside the cart, off the way in
    pstand = stand + u(2.4, 3.4) * np.array([np.cos(cart_yaw + turn), np.sin(cart_yaw + turn)])
    place_yaw = cart_yaw + turn + u(-0.3, 0.3)
    pedge = pstand + place_stand_off * np.array([np.cos(place_yaw), np.sin(place_yaw)])
    return SceneParams(
        seed=int(seed),
        start=(float(start[0]), float(start[1]), float(start[2])),
        cart=(float(edge[0]), float(edge[1]), float(cart_yaw)),
        cart_height=cart_height,
        object_xy_setback=(float(setback), float(lateral)),
        place_kind=place_kind,
        place=(float(pedge[0]), float(pedge[1]), float(place_yaw)),
        place_height=place_height,
        walk_speed=float(u(0.5, 0.75)),
        turn_rate=float(u(0.9, 1.1)),
        ready=ready,
        reach=reach,
        carry=carry,
        place_reach=place_reach,
        stand_off=stand_off,
        place_stand_off=place_stand_off,
        reach_time=float(u(0.8, 1.4)),
        place_time=float(u(0.8, 1.4)),
        hold_time=float(u(0.2, 0.5)),
        arm_time=float(u(0.8, 1.3)),
        leave_back_time=float(u(1.2, 2.0)),
    )


def apply_scene(model: mujoco.MjModel, data: mujoco.MjData, p: SceneParams) -> None:
    """Reset ``data`` to the seed's initial state (robot, furniture, object)."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = default_qpos(model, *p.start)
    mid = {n: model.body(n).mocapid[0] for n in FURNITURE}
    for n in FURNITURE:
        data.mocap_pos[mid[n]] = PARK + np.array([0.0, 3.0 * mid[n], 0.0])
        data.mocap_quat[mid[n]] = (1, 0, 0, 0)
    cx, cy, cyaw = p.cart
    data.mocap_pos[mid["cart"]] = (cx, cy, p.cart_height)
    data.mocap_quat[mid["cart"]] = _yaw_quat(cyaw)
    px, py, pyaw = p.place
    data.mocap_pos[mid[p.place_kind]] = (px, py, p.place_height)
    data.mocap_quat[mid[p.place_kind]] = _yaw_quat(pyaw)
    setback, lateral = p.object_xy_setback
    fwd = np.array([np.cos(cyaw), np.sin(cyaw)])
    left = np.array([-np.sin(cyaw), np.cos(cyaw)])
    oxy = np.array([cx, cy]) + setback * fwd + lateral * left
    jadr = model.jnt_qposadr[model.joint("object_free").id]
    data.qpos[jadr : jadr + 3] = (oxy[0], oxy[1], p.cart_height + OBJECT_HALF[2] + 0.001)
    data.qpos[jadr + 3 : jadr + 7] = _yaw_quat(cyaw)
    mujoco.mj_forward(model, data)
