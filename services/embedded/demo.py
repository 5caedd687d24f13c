"""`prism demo`: a reduced Table I on g1_conveyor (or another scenario), run by the embedded runtime.

PRISM (N0 = N_I = 3, nine refinement iterations, so 30 training trajectories as the paper's
"30 Traj." point) against full-buffer uniform training at matched data volume and at matched
trajectory exposure, tested on six held-out trajectories. Everything computed goes into
``OUT/prism.db`` through the same SQL store and worker processes as ``prism campaign run``, so an
interrupted demo resumes where it stopped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prism_core.campaign import CampaignConfig, scenario_config
from prism_core.campaign_run import Progress
from prism_core.experiments.common import Session
from prism_core.experiments.refine import refine
from services.embedded.pool import ProcessExecutor
from services.embedded.runner import campaign_store

DEMO_SCENARIO = "g1_conveyor"
DEMO_SETTINGS: dict[str, Any] = {"iterations": 9, "n_test": 6}


def demo_config(scenario: str = DEMO_SCENARIO, **overrides: Any) -> CampaignConfig:
    return scenario_config(
        scenario, **(DEMO_SETTINGS | {k: v for k, v in overrides.items() if v is not None})
    )


def run_demo(
    out: Path, *, config: CampaignConfig, workers: int | None = None, progress: Progress | None = None
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    with (
        campaign_store(out / "prism.db", "demo", config) as store,
        ProcessExecutor(config, workers) as executor,
    ):
        session = Session(config, out, progress=progress, store=store, executor=executor)
        data = refine(config, out, cache_dir=out, progress=progress, session=session)
    data["database"] = str(out / "prism.db")
    return data
