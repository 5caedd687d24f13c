"""A replay render's temporary directory: removed however the render ends, and one a killed
worker left behind removed by the next render (while one whose process lives is kept); what a
viewer is told of a transient fault names its kind and no internals."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time

import pytest
from sqlalchemy.exc import OperationalError

from services.worker import replay_job
from services.worker.replay_job import DIR_PREFIX, render_dir, sweep, transient_reason


@pytest.fixture
def tmp(tmp_path, monkeypatch):
    monkeypatch.setattr(replay_job.tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(replay_job, "_YOUNG_S", 0.5)
    return tmp_path


def _age(path, seconds: float) -> None:
    for p in (path, *path.iterdir()):
        t = time.time() - seconds
        os.utime(p, (t, t))


def test_the_directory_is_removed_when_the_render_fails(tmp):
    with pytest.raises(OSError), render_dir() as d:
        (d / "replay.part.mp4").write_bytes(b"half a video")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert not list(tmp.iterdir())


def test_a_dead_renders_directory_is_swept_and_a_live_ones_kept(tmp):
    # a render in another process: it holds its directory's lock until it dies
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from services.worker.replay_job import render_dir\n"
            "with render_dir() as d:\n    print(d, flush=True); time.sleep(600)",
        ],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(tmp)},
    )
    try:
        live = holder.stdout.readline().strip()
        assert live and os.path.isdir(live)
        _age(tmp / os.path.basename(live), 60)
        assert sweep() == [] and os.path.isdir(live)  # its process lives: kept
        holder.kill()
        holder.wait()
        assert os.path.isdir(live)  # SIGKILL: nobody cleaned up
        assert [str(p) for p in sweep()] == [live]
    finally:
        holder.kill()
        holder.wait()
    young = tmp / f"{DIR_PREFIX}being-set-up"
    young.mkdir()
    assert sweep() == []  # no lock yet, but young: being set up right now
    _age(young, 60)
    assert sweep() == [young]
    with render_dir() as mine:  # the sweep at a render's start leaves the render's own alone
        _age(mine, 60)
        assert sweep() == [] and mine.is_dir()


@pytest.mark.parametrize(
    ("exc", "told"),
    [
        (OSError(errno.ENOSPC, "No space left on device"), "the server's disk is full"),
        (OSError("[Errno 32] Broken pipe\n\nFFMPEG COMMAND:\n/usr/bin/ffmpeg -y o.mp4"), "not be written"),
        (MemoryError(), "ran out of memory"),
        (OperationalError("SELECT 1", {}, Exception("connection refused")), "database was unreachable"),
        (RuntimeError("/opt/secret/path exploded"), "internal error (RuntimeError;"),
    ],
)
def test_what_a_viewer_is_told_of_a_transient_fault(exc, told, monkeypatch):
    monkeypatch.setattr(replay_job, "_disk_low", lambda: False)
    said = transient_reason(exc)
    assert told in said
    for leak in ("ffmpeg", "FFMPEG", "/", "Errno", "secret", "SELECT"):
        assert leak not in said, said
