"""NaN and ±inf as None: JSON has no such numbers, and a metric that could not be computed is NaN."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every NaN or ±inf float, at any depth of dicts, lists and tuples, replaced by None;
    numpy scalars become Python numbers on the way, so the result is JSON as it stands."""
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_or_none(v) for v in obj]
    return obj
