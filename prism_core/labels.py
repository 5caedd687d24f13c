"""Outcome of one fallback rollout: the label, why, and what produced it (for reproduction)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any


class Reason(StrEnum):
    """Why a rollout ended. Only MRC_REACHED is safe."""

    MRC_REACHED = "mrc_reached"
    COLLISION = "collision"  # robot (or the payload it holds) touches a scene object other than the floor
    FLOOR_CONTACT = "floor_contact"  # a robot geom other than the feet touches the floor
    FELL = "fell"  # pelvis too low or torso tilted past the threshold
    JOINT_LIMIT = "joint_limit"
    TIMEOUT = "timeout"  # still safe but not at rest in the MRC by T_max
    SIM_ERROR = "sim_error"  # MuJoCo reported an instability; never counted as safe

    @property
    def safe(self) -> bool:
        return self is Reason.MRC_REACHED


REASONS: tuple[Reason, ...] = tuple(Reason)


@dataclass(frozen=True)
class Label:
    """One labeled trigger state. (trigger state, scenario version, dr_seed) reproduce it exactly."""

    scenario: str
    scenario_version: str
    state_index: int
    dr_seed: int
    dr_factors: dict[str, float]
    safe: bool
    reason: Reason
    decision_time: float
    steps: int
    contact: tuple[str, str] | None = None
    margins: dict[str, float] = field(default_factory=dict)
    trajectory: str | None = None
    phase: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["reason"] = str(self.reason)
        d["contact"] = list(self.contact) if self.contact else None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Label:
        d = dict(d)
        d["reason"] = Reason(d["reason"])
        d["contact"] = tuple(d["contact"]) if d.get("contact") else None
        return cls(**d)
