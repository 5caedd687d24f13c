"""``prism score``'s whole job on files: score a log, then write the scored MCAP and its PNG
together (each to a ``.part`` file first, renamed only once both exist: a failure leaves neither)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from prism_core.score.mcap_out import write_scored_mcap
from prism_core.score.plot import plot_scored
from prism_core.score.run import ScoredLog, score_log

if TYPE_CHECKING:
    from prism_core.learning.monitor import Monitor
    from prism_core.scenarios.base import Scenario


def default_encoding(scored: ScoredLog) -> str:
    """The log's own encoding for the PRISM channels (ROS 2 logs get ROS 2 messages)."""
    return "ros2" if "ros2" in scored.summary.encoding.split("+") else "json"


def score_files(
    log: Path,
    mon: Monitor,
    scenario: Scenario,
    out: Path,
    *,
    png: Path | None,
    scene: dict[str, Any] | None = None,
    encoding: str | None = None,
    rate_hz: float | None = None,
    alpha: float | None = None,
) -> ScoredLog:
    scored = score_log(log, mon, scenario, scene, rate_hz=rate_hz, alpha=alpha, name=str(log))
    enc = encoding or default_encoding(scored)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    made: list[Path] = []
    try:
        with part.open("wb") as fh:
            copied = write_scored_mcap(log, scored, fh, enc)
        made.append(part)
        if png is not None:
            plot_scored(scored, png.with_name(png.name + ".part"), title=f"{log.name}: {scenario.name}")
            made.append(png.with_name(png.name + ".part"))
    except BaseException:
        for p in (part, *made):
            p.unlink(missing_ok=True)
        raise
    part.replace(out)
    if png is not None:
        png.with_name(png.name + ".part").replace(png)
    scored.meta |= {
        "out": str(out),
        "png": str(png) if png else None,
        "encoding": enc,
        "copied_messages": copied,
    }
    return scored
