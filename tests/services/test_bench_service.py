"""`prism bench service` runs end to end on a tiny workload and reports its figures (nothing about
speed is asserted: benchmarks print ratios)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from svc_procs import ROOT

pytestmark = pytest.mark.services


def test_bench_service_reports_one_figure_per_worker_count(redis_url):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "services.cli",
            "bench",
            "service",
            "--trajectories",
            "2",
            "--workers",
            "1",
            "--chunk-size",
            "64",
            "--redis-url",
            redis_url,
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr[-2000:]
    (fig,) = json.loads(out.stdout)
    assert fig["workers"] == 1 and fig["labels"] > 100
    assert fig["service_labels_per_s"] > 0 and fig["embedded_labels_per_s"] > 0
    assert fig["ratio"] == pytest.approx(fig["service_labels_per_s"] / fig["embedded_labels_per_s"])
