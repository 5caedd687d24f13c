"""Starting the services as real processes (`prism api|worker|trainer`), the way a user runs them.

The process helpers are the benchmarks' own (``services.procs``); only the tests' environment is here.
"""

from __future__ import annotations

from pathlib import Path

from services.procs import ROOT, child_env, free_port, wait_until
from services.procs import ServiceProc as Proc

__all__ = ["ROOT", "Proc", "free_port", "service_env", "wait_until"]


def service_env(db_url: str, redis_url: str, data_dir: Path, **extra: str) -> dict[str, str]:
    from svc_helpers import READ, WRITE

    env = child_env(
        PRISM_DATABASE_URL=db_url,
        PRISM_REDIS_URL=redis_url,
        PRISM_DATA_DIR=str(data_dir),
        PRISM_API_KEYS=f"{READ}:read,{WRITE}:write",
        PRISM_QUEUE_NAME=f"prism-e2e-{data_dir.name}",
        PRISM_LEASE_TTL="2",
        PRISM_TRAINER_POLL="0.2",
        PRISM_TRAINER_LOCK_TTL="3",
        PRISM_CHUNK_SIZE="64",
        # these tests run block_brake campaigns: serving only it keeps them free of the G1 assets
        PRISM_SCENARIOS="block_brake",
        OMP_NUM_THREADS="1",
    )
    env.update(extra)
    return env
