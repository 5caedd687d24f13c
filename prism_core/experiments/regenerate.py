"""One command for docs/results/: every table and figure of both G1 scenarios, with versions.

For each scenario: Table I over repeated campaigns with the acquisition comparison, calibration
and the risk at the button (``refine``), Tables II-IV (``dr``, ``stride``, ``alpha``); for
g1_conveyor also Table V at the paper's K = 11 (``real``). Each step's wall time is recorded in
``regenerate.json`` next to the provenance (prism version, git commit, library versions), so the
folder states what produced it and how long it took on this machine. With ``fresh_cache`` the
label cache starts empty (a folder under ``out``), as a from-scratch regeneration must.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from prism_core.campaign.config import scenario_config
from prism_core.provenance import provenance

SCENARIOS = ("g1_conveyor", "g1_warehouse")
#: Table V at the paper's size
REAL_ITERATIONS = 11
N_TRAIN = {"g1_conveyor": 12, "g1_warehouse": 12}


def regenerate(
    out: Path,
    *,
    cache_dir: Path,
    scenarios: Sequence[str] = SCENARIOS,
    campaign_seeds: int = 5,
    iterations: int | None = None,
    compare_campaigns: int = 2,
    steps: Sequence[str] = ("refine", "dr", "stride", "alpha", "real"),
    nthread: int | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    from prism_core.experiments.ablations import alpha, dr, stride
    from prism_core.experiments.real import real
    from prism_core.experiments.refine import refine

    out = Path(out)
    record: dict[str, Any] = {"steps": [], "provenance": provenance(), "cache": str(cache_dir)}
    started = time.monotonic()
    for sc in scenarios:
        cfg = scenario_config(sc, iterations=iterations)
        for step in steps:
            t0 = time.monotonic()
            where = out / f"{sc}_{step}"
            if step == "refine":
                refine(
                    cfg,
                    where,
                    cache_dir=cache_dir,
                    acquisitions=("loss", "margin", "ensemble"),
                    campaign_seeds=campaign_seeds,
                    compare_campaigns=min(compare_campaigns, campaign_seeds),
                    nthread=nthread,
                    progress=progress,
                )
            elif step in ("dr", "stride", "alpha"):
                fn = {"dr": dr, "stride": stride, "alpha": alpha}[step]
                fn(
                    scenario_config(sc),
                    where,
                    cache_dir=cache_dir,
                    n_train=N_TRAIN[sc],
                    nthread=nthread,
                    progress=progress,
                )
            elif step == "real":
                if sc != "g1_conveyor":
                    continue  # Table V's stand-in robot logs are the conveyor task's
                real(
                    scenario_config(sc, iterations=REAL_ITERATIONS),
                    where,
                    cache_dir=cache_dir,
                    nthread=nthread,
                    progress=progress,
                )
            else:
                raise ValueError(f"unknown step {step!r}")
            record["steps"].append(
                {
                    "scenario": sc,
                    "step": step,
                    "out": str(where),
                    "wall_seconds": round(time.monotonic() - t0, 1),
                }
            )
            _write(out, record, started)  # after every step: a cut-short run says how far it got
    record["wall_seconds"] = round(time.monotonic() - started, 1)
    _write(out, record, started)
    return record


def _write(out: Path, record: dict[str, Any], started: float) -> None:
    out.mkdir(parents=True, exist_ok=True)
    record["wall_seconds_so_far"] = round(time.monotonic() - started, 1)
    (out / "regenerate.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
