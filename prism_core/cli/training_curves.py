"""A monitor's per-epoch losses (``learning.curves.member_curves``) as
a few lines of text: one per ensemble member, with a sparkline of each curve."""

from __future__ import annotations

from typing import Any

import numpy as np

BARS = "▁▂▃▄▅▆▇█"
WIDTH = 30  # characters of a sparkline: a 200-epoch curve is averaged into this many bins


def sparkline(values: list[float], width: int = WIDTH) -> str:
    """``values`` as bars from ▁ (the smallest) to █ (the largest), binned to at most ``width``; on a
    log scale when all are positive (a loss's first epochs would flatten the rest otherwise)."""
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return ""
    if v.size > width:  # equal bins of epochs, each shown as its mean
        v = np.array([b.mean() for b in np.array_split(v, width)])
    if np.all(v > 0):
        v = np.log(v)
    lo, hi = float(v.min()), float(v.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        return BARS[0] * v.size
    idx = np.round((v - lo) / (hi - lo) * (len(BARS) - 1)).astype(int)
    return "".join(BARS[i] for i in idx)


def curve_lines(members: list[dict[str, Any]]) -> list[str]:
    """One line per ensemble member of ``learning.curves.member_curves``: epochs, the kept epoch
    and both curves first → last."""
    lines = []
    for i, m in enumerate(members):
        train, held = m["train_loss"], m["holdout_loss"]
        head = f"member {i}: {m['epochs']} epochs, "
        if held:
            head += f"best epoch {m['best_epoch']} (held-out loss {m['best_holdout_loss']:.4f})"
        else:
            head += "no held-out split (too few of a class): the full epoch budget, no early stopping"
        line = f"{head}; train loss {train[0]:.4f} {sparkline(train)} {train[-1]:.4f}"
        if held:
            line += f"; held-out {held[0]:.4f} {sparkline(held)} {held[-1]:.4f}"
        lines.append(line)
    return lines
