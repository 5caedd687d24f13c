"""A calibration map applied to the monitor's raw output so that V̂ reads as P(safe stop | x).

Class-weighted training shifts the raw ensemble mean away from the posterior, and a net trained to
low loss is overconfident; a monotone map fitted on the validation set corrects both without
changing the ranking (so AUROC and the refinement's ordering are untouched).

The map is plain data (kind + numbers) so that it travels in the monitor file, the ONNX graph and
the model card alike. Both kinds are written in a form that ONNX evaluates with the same few
operators, so the deployed graph and :meth:`CalibrationMap.apply` agree to float rounding:

- ``temperature``: ``sigmoid(logit(p) / T + b)`` (Platt scaling in logit space; ``T > 1`` softens);
- ``isotonic``: a non-decreasing piecewise-linear curve through knots ``(x_i, y_i)``, evaluated as
  ``y_0 + Σ_i (y_{i+1} − y_i) · clip((p − x_i) / (x_{i+1} − x_i), 0, 1)``, which equals linear
  interpolation inside the knots and is flat outside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from prism_core.errors import InputError

CalibrationKind = Literal["identity", "temperature", "isotonic"]
KINDS: tuple[CalibrationKind, ...] = ("identity", "temperature", "isotonic")
#: raw scores are clipped this far inside (0, 1) before the logit, as the ONNX graph does
LOGIT_EPS = 1e-6


@dataclass(frozen=True)
class CalibrationMap:
    """A monotone map raw V̂ -> calibrated V̂ (identity by default)."""

    kind: CalibrationKind = "identity"
    temperature: float = 1.0
    bias: float = 0.0
    knots_x: tuple[float, ...] = ()
    knots_y: tuple[float, ...] = ()
    #: how the map was chosen (e.g. the validation ECE of each candidate); informational
    fitted_on: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"calibration kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise InputError(f"calibration temperature must be finite and > 0, got {self.temperature}")
        if not math.isfinite(self.bias):
            raise InputError(f"calibration bias must be finite, got {self.bias}")
        if self.kind == "isotonic":
            x = np.asarray(self.knots_x, dtype=np.float64)
            y = np.asarray(self.knots_y, dtype=np.float64)
            if x.size < 2 or x.shape != y.shape:
                raise InputError("isotonic calibration needs ≥ 2 knots with as many x as y values")
            if not (np.isfinite(x).all() and np.isfinite(y).all()):
                raise InputError("isotonic calibration knots must be finite")
            if np.any(np.diff(x) <= 0):
                raise InputError("isotonic calibration knots_x must be strictly increasing")
            if np.any(np.diff(y) < 0) or y.min() < 0 or y.max() > 1:
                raise InputError("isotonic calibration knots_y must be non-decreasing within [0, 1]")

    @property
    def is_identity(self) -> bool:
        return self.kind == "identity"

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Calibrated V̂ for raw scores p ∈ [0, 1] (any shape)."""
        p = np.asarray(p, dtype=np.float64)
        if self.kind == "identity":
            return p
        if self.kind == "temperature":
            q = np.clip(p, LOGIT_EPS, 1.0 - LOGIT_EPS)
            z = np.log(q / (1.0 - q)) / self.temperature + self.bias
            return 1.0 / (1.0 + np.exp(-z))
        x = np.asarray(self.knots_x, dtype=np.float64)
        y = np.asarray(self.knots_y, dtype=np.float64)
        ramps = np.clip((p[..., None] - x[:-1]) / np.diff(x), 0.0, 1.0)
        return y[0] + ramps @ np.diff(y)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "temperature": float(self.temperature),
            "bias": float(self.bias),
            "knots_x": [float(v) for v in self.knots_x],
            "knots_y": [float(v) for v in self.knots_y],
            "fitted_on": self.fitted_on,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> CalibrationMap:
        if not d:
            return cls()
        try:
            return cls(
                kind=d.get("kind", "identity"),
                temperature=float(d.get("temperature", 1.0)),
                bias=float(d.get("bias", 0.0)),
                knots_x=tuple(float(v) for v in d.get("knots_x", ())),
                knots_y=tuple(float(v) for v in d.get("knots_y", ())),
                fitted_on=str(d.get("fitted_on", "")),
            )
        except (TypeError, ValueError) as exc:
            raise InputError(f"calibration map is malformed: {exc}") from exc
