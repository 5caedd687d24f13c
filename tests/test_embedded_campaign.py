"""The embedded campaign runner: SQLite persistence, local worker processes, resume without relabeling."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

ARGS = ["campaign", "run", "--scenario", "block_brake", "--iterations", "2", "--workers", "2"]


def _prism(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "services.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
    )


def _count(db: Path, table: str) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as con:
            return int(con.execute(f"SELECT count(*) FROM {table}").fetchone()[0])
    except sqlite3.OperationalError:  # tables not migrated yet
        return 0


def _labels(db: Path) -> dict[tuple[str, int, int], tuple[bool, str]]:
    with sqlite3.connect(db) as con:
        rows = con.execute(
            "SELECT t.key, s.state_index, l.dr_seed, l.safe, l.reason FROM labels l "
            "JOIN trigger_states s ON s.id = l.state_id JOIN trajectories t ON t.id = s.trajectory_id"
        ).fetchall()
    return {(k, i, d): (bool(safe), reason) for k, i, d, safe, reason in rows}


def _curves(db: Path) -> dict[int, dict]:
    """Each stored monitor's per-epoch losses (the monitors row's metrics JSON)."""
    with sqlite3.connect(db) as con:
        rows = con.execute("SELECT iteration, metrics FROM monitors").fetchall()
    return {k: json.loads(m)["curves"] for k, m in rows}


def _run_to_end(db: Path, cwd: Path) -> dict:
    proc = _prism(*ARGS, "--db", str(db), "--json", cwd=cwd)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    return json.loads(stdout)


@pytest.mark.slow  # a whole campaign with local worker processes, killed and resumed (minutes)
def test_killed_campaign_resumes_without_relabeling(tmp_path: Path) -> None:
    db = tmp_path / "killed.db"
    proc = _prism(*ARGS, "--db", str(db), cwd=tmp_path)
    deadline = time.monotonic() + 300
    while _count(db, "labels") < 300:  # stop it mid-campaign, after some chunks are committed
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "campaign stored no labels within 300 s"
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    stored_before = _count(db, "labels")
    assert _count(db, "iterations") < 3, "the campaign finished before it was killed"

    resumed = _run_to_end(db, tmp_path)
    fresh_db = tmp_path / "fresh.db"
    fresh = _run_to_end(fresh_db, tmp_path)

    total = _count(db, "labels")
    # the rerun computed exactly what was missing: nothing stored twice, nothing relabeled
    assert resumed["labels_computed"] == total - stored_before
    assert fresh["labels_computed"] == total
    assert _labels(db) == _labels(fresh_db)
    assert [r["n_labels"] for r in resumed["iterations"]] == [r["n_labels"] for r in fresh["iterations"]]
    assert len(resumed["iterations"]) == 3
    # the embedded runtime keeps each monitor's training curves, the same after a kill and resume
    curves = _curves(db)
    assert sorted(curves) == [0, 1, 2] and curves == _curves(fresh_db)
    assert all(len(c["train_loss"][0]) >= 1 for c in curves.values())

    again = _run_to_end(db, tmp_path)  # a finished campaign: rerunning computes nothing
    assert again["labels_computed"] == 0
    assert again["iterations"] == resumed["iterations"]

    proc = _prism(*ARGS[:4], "--iterations", "3", "--db", str(db), cwd=tmp_path)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2, "a changed config under the same campaign name must be refused"
    assert "different config" in stderr
