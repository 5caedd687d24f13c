"""The replay job: render one label's fallback rollout to a video and store it with its row.

A label that does not reproduce fails its replay for good; any other fault (a full disk, the
database or Redis away, a stopped encoder, the job timeout) fails it for now, with a reason a
viewer may read (never the encoder's command line: that goes to the worker's log), and a later
request renders it again (``services.replay_recovery``). While it renders, the worker holds the
replay's lease, so a killed worker's replay is queued again within ``lease_ttl``. Each render
works in a temporary directory of its own, removed on every path; one a killed worker left
behind is removed by the next render on the machine (``render_dir``).
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from redis.exceptions import RedisError
from rq.timeouts import JobTimeoutException
from sqlalchemy.exc import DBAPIError, OperationalError

from prism_core.errors import PrismError
from prism_core.replay.run import replay
from prism_core.scenarios import get_scenario
from services.queueing import replay_lease_key
from services.replay_source import stored_label_request
from services.store.replays import claim, fail, fail_for_now, finish
from services.worker.context import context
from services.worker.lease import held

CONTENT_TYPES = {"mp4": "video/mp4", "gif": "image/gif"}
DIR_PREFIX = "prism-replay-"
_LOCK = ".owner"  # flock'ed by the render using the directory: free once its process is gone
_YOUNG_S = 2.0  # seconds: a younger directory may be being set up right now (not yet locked)
_LOW_DISK = 64 * 2**20  # bytes free below which a write failure is put down to a full disk

log = logging.getLogger("prism.worker.replay")


def render_replay(replay_id: int) -> dict[str, Any]:
    """Render and store replay ``replay_id``; a label that does not reproduce fails it for good."""
    ctx = context()
    with ctx.sessions() as session, session.begin():
        row = claim(session, replay_id)
        if row is None:
            return {"replay": replay_id, "skipped": "done or gone"}
        label_id, attempts = row.label_id, row.attempts
    with held(ctx.redis, replay_lease_key(replay_id), ctx.settings.lease_ttl):
        try:
            with ctx.sessions() as session:
                scenario_name, req = stored_label_request(session, label_id)
            scenario = get_scenario(scenario_name)
            with render_dir() as tmp:
                result = replay(scenario, req, tmp / "replay.mp4")
                video = result.path.read_bytes()
                meta = {k: v for k, v in result.summary().items() if k != "out"}
        except PrismError as exc:  # the label does not reproduce, or the input is bad: no retry helps
            with ctx.sessions() as session, session.begin():
                fail(session, replay_id, str(exc))
            return {"replay": replay_id, "failed": str(exc)}
        except Exception as exc:  # for now: rendered again on a later request
            reason = transient_reason(exc)
            log.warning(
                "replay %d (attempt %d) failed for now: %s", replay_id, attempts, reason, exc_info=True
            )
            with ctx.sessions() as session, session.begin():
                fail_for_now(session, replay_id, reason)
            return {"replay": replay_id, "retry": reason, "attempt": attempts}
        with ctx.sessions() as session, session.begin():
            finish(session, replay_id, video, CONTENT_TYPES[result.kind], meta)
    return {"replay": replay_id, "bytes": len(video), "frames": result.frames}


def transient_reason(exc: BaseException) -> str:
    """What a viewer is told of a fault that may pass: its kind, no paths, commands or traces."""
    code = exc.errno if isinstance(exc, OSError) else None
    if code in (errno.ENOSPC, errno.EDQUOT) or _disk_low():
        return "the server's disk is full"
    if isinstance(exc, MemoryError) or code == errno.ENOMEM:
        return "the server ran out of memory"
    if isinstance(exc, JobTimeoutException):
        return "the render took longer than the job timeout"
    if isinstance(exc, OperationalError | DBAPIError):
        return "the database was unreachable"
    if isinstance(exc, RedisError):
        return "the queue was unreachable"
    if isinstance(exc, OSError):
        return "the video could not be written"
    return f"an internal error ({type(exc).__name__}; the worker's log has the details)"


def _disk_low() -> bool:
    try:
        return shutil.disk_usage(tempfile.gettempdir()).free < _LOW_DISK
    except OSError:
        return False


@contextmanager
def render_dir() -> Iterator[Path]:
    """A temporary directory for one render, removed when the block ends however it ends; first,
    the directories of renders whose process died (SIGKILL, a crash) are removed."""
    sweep()
    path = Path(tempfile.mkdtemp(prefix=DIR_PREFIX))
    fd = -1
    try:
        fd = os.open(path / _LOCK, os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX)  # held until this process closes it, or dies
        yield path
    finally:
        if fd >= 0:
            os.close(fd)
        shutil.rmtree(path, ignore_errors=True)


def sweep(root: Path | None = None) -> list[Path]:
    """Remove the render directories under ``root`` (the temp dir) that no live process holds;
    returns them. A directory is held while its lock file is flock'ed, which ends with its process
    (whatever PID namespace it runs in, on this filesystem)."""
    base = Path(root or tempfile.gettempdir())
    gone: list[Path] = []
    for d in base.glob(DIR_PREFIX + "*"):
        if not d.is_dir() or d.is_symlink():
            continue
        if _abandoned(d):
            shutil.rmtree(d, ignore_errors=True)
            gone.append(d)
    return gone


def _abandoned(d: Path) -> bool:
    lock = d / _LOCK
    try:
        # a render sets its directory up (mkdtemp, open, flock) in a moment: leave young ones be
        if time.time() - (lock if lock.exists() else d).stat().st_mtime < _YOUNG_S:
            return False
        fd = os.open(lock, os.O_RDWR)
    except FileNotFoundError:  # no lock file for a minute: its process died setting it up
        return True
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # its render still runs
    finally:
        os.close(fd)
    return True
