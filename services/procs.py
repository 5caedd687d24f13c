"""Running the services as real child processes (`prism api|worker|trainer`), the way a user runs
them: shared by the benchmarks (``services/bench``) and the service tests, so both start, wait
for and stop their children the same way."""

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

from prism_core.errors import PrismError

ROOT = Path(__file__).resolve().parents[1]  # the checkout: children import `services` from here
T = TypeVar("T")


class GaveUpWaiting(PrismError, AssertionError):
    """A bounded wait ran out: a benchmark's error, and a test's failed assertion."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on (the OS's pick)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child_env(*, keep: tuple[str, ...] = (), **prism: str) -> dict[str, str]:
    """This process's environment without its ``PRISM_*`` variables (except those in ``keep``),
    with the checkout first on PYTHONPATH and ``prism`` (name -> value) added: a child sees only
    the settings it is given."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PRISM_") or k in keep}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    env.update(prism)
    return env


class ServiceProc:
    """One `prism <command>` child with its output (stdout and stderr) in a log file."""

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

    def running(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> None:
        """SIGKILL: no cleanup, no goodbye, as when a machine dies."""
        self.popen.send_signal(signal.SIGKILL)
        self.popen.wait()

    def stop(self, grace: float = 10.0) -> None:
        """SIGTERM, then SIGKILL if it is still running after ``grace`` seconds."""
        if self.running():
            self.popen.terminate()
            try:
                self.popen.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.kill()
        self._fh.close()

    def tail(self, n: int = 40) -> str:
        """The last ``n`` lines of its log."""
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-n:])


def wait_until(check: Callable[[], T], what: str, limit: float = 180.0, every: float = 0.2) -> T:
    """Poll ``check`` until it returns something truthy; a bounded wait, not a timing assertion."""
    end = time.monotonic() + limit
    while True:
        got = check()
        if got:
            return got
        if time.monotonic() > end:
            raise GaveUpWaiting(f"gave up waiting for {what} after {limit:.0f} s")
        time.sleep(every)
