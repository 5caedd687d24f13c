"""Summaries of a set of labels: counts, unsafe ratio per phase, reasons, V_stop spread."""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from typing import Any

from prism_core.labeling import stop_probability
from prism_core.labels import Label


def summarize(labels: Sequence[Label]) -> dict[str, Any]:
    """``count``, ``unsafe`` (count), ``unsafe_ratio``, ``by_phase``, ``by_reason``, ``states``.

    With several rollouts per state, ``v_stop`` counts the states whose rollouts all agreed and
    those with a mixed outcome.
    """
    n = len(labels)
    unsafe = sum(1 for lab in labels if not lab.safe)
    phases: dict[str, list[Label]] = defaultdict(list)
    for lab in labels:
        phases[lab.phase or "?"].append(lab)
    by_phase = {
        ph: {
            "count": len(labs),
            "unsafe": sum(1 for x in labs if not x.safe),
            "unsafe_ratio": sum(1 for x in labs if not x.safe) / len(labs),
        }
        for ph, labs in phases.items()
    }
    by_reason = dict(sorted(Counter(str(lab.reason) for lab in labels).items()))
    per_state: dict[tuple[str | None, int], list[Label]] = defaultdict(list)
    for lab in labels:
        per_state[(lab.trajectory, lab.state_index)].append(lab)
    summary: dict[str, Any] = {
        "count": n,
        "states": len(per_state),
        "unsafe": unsafe,
        "unsafe_ratio": unsafe / n if n else 0.0,
        "by_phase": by_phase,
        "by_reason": by_reason,
    }
    if any(len(v) > 1 for v in per_state.values()):
        p = [stop_probability(v)[2] for v in per_state.values()]
        summary["v_stop"] = {
            "always_safe": sum(1 for x in p if x == 1.0),
            "never_safe": sum(1 for x in p if x == 0.0),
            "mixed": sum(1 for x in p if 0.0 < x < 1.0),
            "mean": sum(p) / len(p),
        }
    return summary
