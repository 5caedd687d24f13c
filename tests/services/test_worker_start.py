"""A worker starts fast: nothing on its path imports torch, and the start-up benchmark reports its figure."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from services.cli import app

pytestmark = pytest.mark.services


def test_the_worker_path_never_imports_torch():
    code = (
        "import sys; import services.cli, services.worker.jobs, services.worker.runner; "
        "from services.worker.context import preload; preload(['block_brake']); "
        "print(sorted(m for m in ('torch', 'prism_core.learning.monitor') if m in sys.modules))"
    )
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert got.stdout.strip() == "[]", got.stdout + got.stderr


def test_bench_worker_start_reports_seconds_to_ready(redis_url):
    result = CliRunner().invoke(
        app,
        [
            "bench",
            "worker-start",
            "--scenario",
            "block_brake",
            "--repeats",
            "1",
            "--redis-url",
            redis_url,
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    (fig,) = json.loads(result.stdout)
    assert fig["scenarios"] == ["block_brake"] and len(fig["seconds"]) == 1
    assert fig["median_s"] > fig["python_floor_s"] > 0
