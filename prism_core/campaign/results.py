"""The result row of one campaign iteration (a row of Table I)."""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator


class IterationResult(BaseModel):
    """One row of Table I: what iteration k trained on and how its monitor did on the test set."""

    model_config = ConfigDict(extra="forbid")

    iteration: int
    n_trajectories: int
    n_labels: int
    n_new_labels: int
    #: rollouts simulated for training so far (labels left out of training too) and distinct states
    n_rollouts: int | None = None
    n_states: int | None = None
    n_coarse: int = 0
    n_fine: int = 0
    n_triggers: int = 0
    #: rollouts this iteration spent on adaptive repeats
    n_repeats: int = 0
    threshold: float | None = None
    unsafe_ratio: float
    n_test: int
    test_unsafe_ratio: float | None = None
    safe_acc: float | None = None
    unsafe_acc: float | None = None
    false_safe_rate: float | None = None
    auroc: float | None = None
    #: intervals: trajectory-clustered bootstrap over the test trajectories (``ci_method``)
    safe_acc_ci: tuple[float, float] | None = None
    unsafe_acc_ci: tuple[float, float] | None = None
    false_safe_ci: tuple[float, float] | None = None
    auroc_ci: tuple[float, float] | None = None
    ci_method: str | None = None
    #: the same monitor on the validation set: what any choice of iteration may look at
    val_safe_acc: float | None = None
    val_unsafe_acc: float | None = None
    val_auroc: float | None = None
    #: against V_stop on the repeated test states (``learning.vstop``; only with val_repeats and
    #: test_repeats > 1): Brier and log-loss of V̂ calibrated on validation, pooled-rollout AUROC,
    #: and the accuracies at the operating point τ chosen on validation
    vstop_brier: float | None = None
    vstop_brier_ci: tuple[float, float] | None = None
    vstop_logloss: float | None = None
    vstop_auroc: float | None = None
    vstop_unsafe_acc: float | None = None
    vstop_unsafe_acc_ci: tuple[float, float] | None = None
    vstop_safe_acc: float | None = None
    vstop_tau: float | None = None
    #: why a metric is missing or weak, e.g. a test set without unsafe labels (never silent nulls)
    warnings: list[str] = Field(default_factory=list)
    #: prism version, git commit, library and scenario versions that computed the row
    provenance: dict[str, Any] | None = None

    @field_validator("*", mode="before")
    @classmethod
    def _nan_to_none(cls, v: Any) -> Any:
        return None if isinstance(v, float) and math.isnan(v) else v
