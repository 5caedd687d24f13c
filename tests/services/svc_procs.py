"""Starting the services as real processes (`prism api|worker|trainer`), the way a user runs them."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

ROOT = Path(__file__).resolve().parents[2]
T = TypeVar("T")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def service_env(db_url: str, redis_url: str, data_dir: Path, **extra: str) -> dict[str, str]:
    from svc_helpers import READ, WRITE

    env = {k: v for k, v in os.environ.items() if not k.startswith("PRISM_")}
    env.update(
        PYTHONPATH=str(ROOT),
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


class Proc:
    """One `prism <command>` child with its output in a log file (shown when a test fails)."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._fh = log.open("ab")
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "services.cli", *args],
            env=env,
            cwd=ROOT,
            stdout=self._fh,
            stderr=subprocess.STDOUT,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def kill(self) -> None:
        """SIGKILL: no cleanup, no goodbye, as when a machine dies."""
        self.popen.send_signal(signal.SIGKILL)
        self.popen.wait()

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
        self._fh.close()

    def tail(self, n: int = 40) -> str:
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])


def wait_until(check: Callable[[], T], what: str, limit: float = 180.0, every: float = 0.2) -> T:
    """Poll ``check`` until it returns something truthy; a bounded wait, not a timing assertion."""
    end = time.monotonic() + limit
    while True:
        got = check()
        if got:
            return got
        if time.monotonic() > end:
            raise AssertionError(f"gave up waiting for {what} after {limit:.0f} s")
        time.sleep(every)
