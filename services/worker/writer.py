"""Where a job commits its chunk: inline, or on a background thread while the next chunk labels.

A worker's chunk is compute (labeling, CPU) then one transaction (SQL, mostly waiting on the
database). ``BackgroundCommits`` lets job k's transaction run while job k+1 loads and labels:
- at most one commit is outstanding: job k+1 hands its commit over only after k's has ended, so
  memory stays bounded and commits land in job order;
- the commit is the same code the inline path runs (its own session and transaction; the chunk is
  'finished' in the transaction that stores its labels, its lease is held until then), so a
  process that dies with a commit outstanding leaves that chunk 'started' with an expiring lease
  and the reconciler re-queues it: no label lost, none stored twice (unique per state and seed);
- a commit that fails has already put its own chunk back (queued, with the traceback; failed for
  bad data) as a failed job would; the exception is logged, and re-raised by ``drain`` to whoever
  waits for the last commit (the worker at exit, a test).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Protocol

log = logging.getLogger("prism.worker")

Commit = Callable[[], dict[str, Any]]  # a job's transaction; it returns the job's result


class Commits(Protocol):
    def submit(self, commit: Commit) -> dict[str, Any] | None:
        """Run ``commit``: its result if it ran now, None if it runs in the background."""
        ...

    def drain(self) -> None:
        """Wait for every outstanding commit; raise if the last one failed."""
        ...


class InlineCommits:
    """Commit inside the job (tests and any caller of ``run_chunk`` that expects it committed)."""

    def submit(self, commit: Commit) -> dict[str, Any] | None:
        return commit()

    def drain(self) -> None:
        return None


class BackgroundCommits:
    """One background thread, at most one commit outstanding (see the module's docstring)."""

    def __init__(self) -> None:
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="prism-commit")
        self._pending: Future[dict[str, Any]] | None = None

    def submit(self, commit: Commit) -> None:
        self._wait(raise_error=False)  # the previous chunk's failure is its own, not this one's
        self._pending = self._thread.submit(commit)
        return None

    def drain(self) -> None:
        self._wait(raise_error=True)

    def close(self) -> None:
        try:
            self.drain()
        finally:
            self._thread.shutdown(wait=True)

    def _wait(self, *, raise_error: bool) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        error = pending.exception()  # waits
        if error is None:
            return
        log.error("a chunk's commit failed; the chunk was put back for a retry", exc_info=error)
        if raise_error:
            raise error
