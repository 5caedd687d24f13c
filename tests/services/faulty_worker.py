"""`prism worker` with one fault at a chosen moment, for the tests that kill or starve a worker
there. The rest is the real worker: its code, its Redis and database connections, its queues.

``PRISM_TEST_STALL`` (optional) says where it stops dead, printing ``HANDED <job id>`` and waiting
to be killed:
- ``dequeued``: RQ has popped the job's id off the queue, nothing else is done;
- ``prepared``: after RQ's ``prepare_execution`` (the job in the started registry), before
  ``prepare_job_execution`` marks it started;
- ``rendering``: inside a replay's render (its temporary directory made, its lease held).
``PRISM_TEST_DISK_FULL`` (optional) names a file: while it exists, a replay's video is written to
a full disk (``/dev/full``: ffmpeg fails as it does on a full disk); remove it and space is back.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

from services.worker import replay_job, runner

STALL = os.environ.get("PRISM_TEST_STALL", "")
DISK_FULL = os.environ.get("PRISM_TEST_DISK_FULL", "")
assert STALL in ("", "dequeued", "prepared", "rendering"), STALL


def _park(job_id: str) -> None:
    sys.stderr.write(f"HANDED {job_id}\n")
    sys.stderr.flush()
    while True:  # until SIGKILL
        time.sleep(3600)


_execute = runner.AnnouncingWorker.execute_job
_perform = runner.AnnouncingWorker.perform_job
_replay = replay_job.replay


def execute_job(self: Any, job: Any, queue: Any) -> Any:
    if STALL == "dequeued":
        _park(job.id)
    return _execute(self, job, queue)


def perform_job(self: Any, job: Any, queue: Any, execution: Any) -> Any:
    if STALL == "prepared":
        _park(job.id)
    return _perform(self, job, queue, execution)


def replay(scenario: Any, req: Any, out: Path, **kw: Any) -> Any:
    if STALL == "rendering":
        _park(out.parent.name)
    if DISK_FULL and Path(DISK_FULL).exists():
        # where prism_core.replay.encode writes the video before renaming it
        out.with_name(out.stem + ".part" + out.suffix).symlink_to("/dev/full")
    return _replay(scenario, req, out, **kw)


runner.AnnouncingWorker.execute_job = execute_job  # type: ignore[method-assign]
runner.AnnouncingWorker.perform_job = perform_job  # type: ignore[method-assign]
replay_job.replay = replay

if __name__ == "__main__":
    from services.cli import main

    sys.argv = ["prism", "worker", *sys.argv[1:]]
    main()
