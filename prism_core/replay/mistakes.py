"""The monitor's most confident mistakes: what a safety reviewer should watch first."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prism_core.engine.labels import Label, Reason


@dataclass(frozen=True)
class Mistake:
    index: int  # into the labels given
    kind: str  # "false_safe" (V̂ ≥ α on an unsafe label) or "false_unsafe"
    v_hat: float


def confident_mistakes(labels: Sequence[Label], v_hat: np.ndarray, alpha: float, k: int) -> list[Mistake]:
    """Up to ``k`` mistakes, false-safe first (the dangerous kind), each kind most confident first:
    false-safe by highest V̂, false-unsafe by lowest. Nominal contacts are not the fallback's doing
    and are left out."""
    fs, fu = [], []
    for i, (lab, v) in enumerate(zip(labels, np.asarray(v_hat, dtype=float), strict=True)):
        if lab.reason is Reason.NOMINAL_CONTACT:
            continue
        if not lab.safe and v >= alpha:
            fs.append(Mistake(i, "false_safe", float(v)))
        elif lab.safe and v < alpha:
            fu.append(Mistake(i, "false_unsafe", float(v)))
    fs.sort(key=lambda m: (-m.v_hat, m.index))
    fu.sort(key=lambda m: (m.v_hat, m.index))
    return (fs + fu)[: max(0, k)]
