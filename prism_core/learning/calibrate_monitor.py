"""Fit a monitor's calibration map on validation data, as `prism train` and `prism calibrate` do.

The map is chosen by ``reliability.choose_map`` (cross-fitted ECE over validation trajectories,
the same function the experiments use) on the monitor's raw ensemble mean, then stored in the
monitor. The report keeps what a user needs to judge it: the validation ECE of the raw score and
the cross-fitted ECE of the chosen map, and the reliability bins of both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from prism_core.learning.monitor import Monitor
from prism_core.learning.reliability import CalibrationChoice, choose_map, reliability_bins


@dataclass(frozen=True)
class ValidationCalibration:
    """The map fitted on a validation set and how reliable V̂ is on it before and after."""

    choice: CalibrationChoice
    raw: np.ndarray  # raw V̂ of the validation states
    calibrated: np.ndarray  # their out-of-fold calibrated V̂ (map not fitted on their trajectory)
    y: np.ndarray
    n_trajectories: int

    @property
    def ece_raw(self) -> float:
        return self.choice.scores["identity"]["ece"]  # the identity's out-of-fold score is raw V̂

    @property
    def ece_calibrated(self) -> float:
        return self.choice.scores[self.choice.map.kind]["ece"]

    def bins(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Reliability bins of the raw and of the out-of-fold calibrated V̂."""
        return reliability_bins(self.raw, self.y), reliability_bins(self.calibrated, self.y)

    def to_dict(self) -> dict[str, Any]:
        return {
            "map": self.choice.map.to_dict(),
            "cross_fitted": self.choice.scores,
            "n_folds": self.choice.n_folds,
            "validation_ece_raw": self.ece_raw,
            "validation_ece_calibrated": self.ece_calibrated,
            "n_validation_states": int(self.y.size),
            "n_validation_trajectories": self.n_trajectories,
        }


def fit_calibration(
    mon: Monitor, x: np.ndarray, y: np.ndarray, trajectories: np.ndarray | list[Any]
) -> ValidationCalibration:
    """Choose and store ``mon``'s calibration map on validation states (x, y; their trajectories).

    The map acts on the raw score, so an earlier map is replaced, not composed with. α is left
    alone: which scale it is on is the caller's decision (train maps it, calibrate re-certifies it).
    """
    raw = mon.predict_raw(x)
    y = np.asarray(y, dtype=bool)
    groups = np.asarray(trajectories)
    choice = choose_map(raw, y, groups)
    mon.calibration = choice.map
    return ValidationCalibration(choice, raw, choice.out_of_fold, y, len(np.unique(groups)))
