"""Shared helpers of the service tests: settings for a test database, and driving a campaign in-process."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy import text

from prism_core.engine.trajectory import Trajectory
from services.queueing import queue
from services.redis_client import redis_client
from services.settings import Settings
from services.store.db import make_engine, session_factory
from services.store.models import Base
from services.trainer.driver import Planners
from services.trainer.loop import run_pass
from services.worker.context import configure
from services.worker.runner import PrismWorker

READ, WRITE = "test-read-key", "test-write-key"
# small but complete: validation + test + 2 initial trajectories, one refinement iteration
SMALL = {"n0": 2, "n_i": 1, "iterations": 1, "n_val": 1, "n_test": 1, "monitor": {"max_epochs": 20}}


def make_settings(db_url: str, redis_url: str, data_dir: Path, **kw) -> Settings:
    return Settings(
        database_url=db_url,
        redis_url=redis_url,
        data_dir=data_dir,
        api_keys=f"{READ}:read,{WRITE}:write",
        queue_name=f"prism-test-{data_dir.name}",
        **kw,
    )


def trajectory_body(traj: Trajectory) -> dict[str, Any]:
    """POST /v1/trajectories body of a trajectory: one object per state."""
    return {
        "scenario": traj.scenario,
        "rate_hz": traj.rate_hz,
        "start_time": float(traj.time[0]),
        "states": [
            {"physics": p.tolist(), "controller": c.tolist(), "phase": ph}
            for p, c, ph in zip(traj.physics, traj.controller, traj.phase_labels, strict=True)
        ],
    }


def score_body(traj: Trajectory, indices: list[int]) -> dict[str, Any]:
    """POST /v1/campaigns/{id}/score body of some states of a trajectory."""
    states = [
        {"physics": traj.physics[i].tolist(), "controller": traj.controller[i].tolist()} for i in indices
    ]
    return {"scenario": traj.scenario, "states": states}


def auth(key: str = WRITE) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def drive_in_process(settings: Settings, max_passes: int = 50) -> list[dict[int, str]]:
    """Trainer passes with a burst SimpleWorker in between, until no campaign is active."""
    engine = make_engine(settings.db_url)
    sessions = session_factory(engine)
    redis = redis_client(settings)
    configure(settings)
    planners = Planners()
    history = []
    try:
        for _ in range(max_passes):
            did = run_pass(sessions, redis, settings, planners)
            history.append(did)
            if not did:
                break
            PrismWorker([queue(redis, settings)], connection=redis).work(burst=True, logging_level="WARNING")
    finally:
        redis.close()
        engine.dispose()
    return history


def truncate(url: str) -> None:
    engine = make_engine(url)
    with engine.begin() as conn:
        names = ", ".join(t.name for t in Base.metadata.sorted_tables)
        conn.execute(text(f"TRUNCATE {names} RESTART IDENTITY CASCADE"))
    engine.dispose()


def scrape(text: str) -> dict[str, dict[tuple[tuple[str, str], ...], float]]:
    """A /metrics page read with prometheus_client's own parser: sample name -> labels -> value.

    The parser refuses what Prometheus would refuse, so a page that parses here scrapes there.
    """
    from prometheus_client.parser import text_string_to_metric_families

    out: dict[str, dict[tuple[tuple[str, str], ...], float]] = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            out.setdefault(s.name, {})[tuple(sorted(s.labels.items()))] = s.value
    return out


def stored_labels(text: str) -> float:
    """prism_labels_total summed over scenarios and outcomes."""
    return sum(scrape(text).get("prism_labels_total", {}).values())
