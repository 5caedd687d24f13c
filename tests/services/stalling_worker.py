"""`prism worker`, except that it stops dead the moment RQ has handed it its first job, before the
job starts: it prints ``HANDED <job id>`` and waits to be killed. The stranded-job tests kill it
there, the one moment of a worker's death that leaves its job looking queued in no queue.

``PRISM_TEST_STALL`` says where it stops: ``dequeued`` (the id popped off the queue, nothing else
done) or ``prepared`` (after RQ's ``prepare_execution`` put it in the started registry, before
``prepare_job_execution`` marks it started). The rest is the real worker: its code, its Redis and
database connections, its queues.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from services.worker import runner

WHERE = os.environ["PRISM_TEST_STALL"]
assert WHERE in ("dequeued", "prepared"), WHERE


def _park(job: Any) -> None:
    sys.stderr.write(f"HANDED {job.id}\n")
    sys.stderr.flush()
    while True:  # until SIGKILL
        time.sleep(3600)


_execute = runner.AnnouncingWorker.execute_job
_perform = runner.AnnouncingWorker.perform_job


def execute_job(self: Any, job: Any, queue: Any) -> Any:
    if WHERE == "dequeued":
        _park(job)
    return _execute(self, job, queue)


def perform_job(self: Any, job: Any, queue: Any, execution: Any) -> Any:
    if WHERE == "prepared":
        _park(job)
    return _perform(self, job, queue, execution)


runner.AnnouncingWorker.execute_job = execute_job  # type: ignore[method-assign]
runner.AnnouncingWorker.perform_job = perform_job  # type: ignore[method-assign]

if __name__ == "__main__":
    from services.cli import main

    sys.argv = ["prism", "worker", *sys.argv[1:]]
    main()
