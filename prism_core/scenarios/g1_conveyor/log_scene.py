"""The scene of a real ``g1_conveyor`` log: furniture and object poses, nothing of the simulated task.

What a robot team knows from its map or perception, in the odometry (world) frame, metres and
radians; a furniture pose is the middle of the front edge of its working surface, yaw pointing
away from the side the robot works from (as the simulator builds them):

``cart``           [x, y, yaw]   the conveyor cart; ``cart_height`` its top surface (m)
``place_kind``     "table" | "shelf", placed at ``place`` [x, y, yaw], surface at ``place_height``
``object``         [x, y] or [x, y, z]: the object's centre before it is picked (optional);
                   z defaults to resting on the cart top, ``object_yaw`` to the cart's yaw
``object_xy_setback``  [behind the edge, to the left] on the cart: the simulator's way to say it
``grasp_time``     s on the log's clock (time 0 = the first resampled state), optional: from it
                   the object is held by the right hand; ``release_time`` (optional) lets it go

Without an object pose but with a grasp time, the object lay where the hand takes it at the grasp
(read from the log); with neither, there is no object in the scene. Every number is checked
(finite, within bounds); a bad one is an InputError naming the field. Other keys (a simulated
run's script: walking speeds, reach and hold times) are not needed and are ignored, with a note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from prism_core.errors import InputError

PLACE_KINDS = ("table", "shelf")
MAX_COORD = 1000.0  # m from the odometry origin
MAX_HEIGHT = 3.0  # m, furniture surfaces
MAX_TIME = 1e6  # s
POSE_KEYS = (
    "cart",
    "cart_height",
    "place_kind",
    "place",
    "place_height",
    "object",
    "object_yaw",
    "object_xy_setback",
    "grasp_time",
    "release_time",
)


@dataclass(frozen=True)
class G1Scene:
    cart: tuple[float, float, float]
    cart_height: float
    place_kind: str
    place: tuple[float, float, float]
    place_height: float
    object_xy: tuple[float, float] | None = None  # None: from the hand at the grasp, or no object
    object_z: float | None = None  # None: resting on the cart top
    object_yaw: float | None = None  # None: the cart's yaw
    grasp_time: float | None = None
    release_time: float | None = None
    ignored: list[str] = field(default_factory=list)

    def notes(self) -> list[str]:
        out = []
        if self.grasp_time is None:
            out.append("scene: no grasp_time, so the object is never held in the replay")
        if self.object_xy is None and self.grasp_time is None:
            out.append("scene: no object pose and no grasp_time: the replay has no object near the robot")
        elif self.object_xy is None:
            out.append("scene: no object pose: the object lay where the right hand takes it at grasp_time")
        if self.ignored:
            out.append(f"scene: keys not used by a log replay were ignored: {', '.join(self.ignored)}")
        return out


def _where(key: str) -> str:
    return f"g1_conveyor scene field '{key}'"


def _number(scene: dict[str, Any], key: str, lo: float, hi: float, unit: str) -> float:
    v = scene[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{_where(key)} must be a finite number ({unit}), got {v!r}")
    if not lo <= v <= hi:
        raise InputError(f"{_where(key)} must be within [{lo:g}, {hi:g}] {unit}, got {v!r}")
    return float(v)


def _vector(scene: dict[str, Any], key: str, sizes: tuple[int, ...], what: str) -> tuple[float, ...]:
    v = scene[key]
    if not isinstance(v, list | tuple) or len(v) not in sizes:
        raise InputError(f"{_where(key)} must be {what}, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise InputError(f"{_where(key)}[{i}] must be a finite number ({what}), got {x!r}")
        if abs(x) > MAX_COORD:
            raise InputError(f"{_where(key)}[{i}] must be within ±{MAX_COORD:g}, got {x!r}")
        out.append(float(x))
    return tuple(out)


def _pose(scene: dict[str, Any], key: str) -> tuple[float, float, float]:
    x, y, yaw = _vector(scene, key, (3,), "[x, y, yaw] in m and rad")
    return x, y, yaw


def parse_scene(scene: dict[str, Any]) -> G1Scene:
    """The scene of a log, checked; raises InputError naming the first bad or missing field."""
    if not isinstance(scene, dict):
        raise InputError(f"g1_conveyor scene must be an object, got {type(scene).__name__}")
    missing = [k for k in ("cart", "cart_height", "place_kind", "place", "place_height") if k not in scene]
    if missing:
        raise InputError(
            f"g1_conveyor scene lacks {', '.join(missing)} (the furniture poses: cart [x, y, yaw], "
            "cart_height, place_kind, place [x, y, yaw], place_height)"
        )
    kind = scene["place_kind"]
    if kind not in PLACE_KINDS:
        raise InputError(f"{_where('place_kind')} must be one of {', '.join(PLACE_KINDS)}, got {kind!r}")
    cart = _pose(scene, "cart")
    obj_xy = obj_z = None
    if scene.get("object") is not None:
        xyz = _vector(scene, "object", (2, 3), "[x, y] or [x, y, z] in m")
        obj_xy = (xyz[0], xyz[1])
        obj_z = xyz[2] if len(xyz) == 3 else None
    elif scene.get("object_xy_setback") is not None:
        setback, lateral = _vector(scene, "object_xy_setback", (2,), "[setback, lateral] in m")
        c, s = math.cos(cart[2]), math.sin(cart[2])
        obj_xy = (cart[0] + setback * c - lateral * s, cart[1] + setback * s + lateral * c)
    yaw = None
    if scene.get("object_yaw") is not None:
        yaw = _number(scene, "object_yaw", -100.0, 100.0, "rad")
    grasp = release = None
    if scene.get("grasp_time") is not None:
        grasp = _number(scene, "grasp_time", 0.0, MAX_TIME, "s on the log's clock")
    if scene.get("release_time") is not None:
        if grasp is None:
            raise InputError(f"{_where('release_time')} needs a grasp_time before it")
        release = _number(scene, "release_time", 0.0, MAX_TIME, "s on the log's clock")
        if release <= grasp:
            raise InputError(
                f"{_where('release_time')} ({release:g} s) must be after grasp_time ({grasp:g} s)"
            )
    return G1Scene(
        cart=cart,
        cart_height=_number(scene, "cart_height", 0.0, MAX_HEIGHT, "m"),
        place_kind=kind,
        place=_pose(scene, "place"),
        place_height=_number(scene, "place_height", 0.0, MAX_HEIGHT, "m"),
        object_xy=obj_xy,
        object_z=obj_z,
        object_yaw=yaw,
        grasp_time=grasp,
        release_time=release,
        ignored=sorted(k for k in scene if k not in POSE_KEYS),
    )
