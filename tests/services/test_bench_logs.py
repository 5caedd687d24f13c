"""`prism bench logs` runs end to end on a short log and reports both ratios (figures only: the
machine is shared, nothing timed is asserted)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from services.cli import app

pytestmark = [pytest.mark.services, pytest.mark.g1, pytest.mark.slow]


def test_bench_logs_prints_the_time_and_memory_ratios(tmp_path, g1_assets):
    res = CliRunner().invoke(
        app,
        [
            "bench",
            "logs",
            "--encoding",
            "json",
            "--seconds",
            "5",
            "--rate",
            "100",
            "--workdir",
            str(tmp_path),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    (fig,) = json.loads(res.stdout)
    assert fig["encoding"] == "json" and fig["samples"] == 251 and fig["messages"] == 1002
    for key in ("time_ratio", "time_ratio_file_order", "peak_ratio", "growth_ratio"):
        assert fig[key] > 0, key
    assert fig["rss_peak"][0] >= fig["rss_before"][0] > 0
    assert (tmp_path / "g1_5s_100hz_json.mcap").is_file()  # cached for the next run


def test_each_encoding_is_measured_in_an_api_process_of_its_own(tmp_path, g1_assets):
    """The second encoding must not inherit the first one's high-water mark: its own process,
    its own warmed-up baseline, and the growth reported over that baseline."""
    res = CliRunner().invoke(
        app,
        [
            "bench",
            "logs",
            "--encoding",
            "json",
            "--encoding",
            "ros2",
            "--seconds",
            "5",
            "--rate",
            "100",
            "--workdir",
            str(tmp_path),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    first, second = json.loads(res.stdout)
    assert (first["encoding"], second["encoding"]) == ("json", "ros2")
    assert first["api_pid"] != second["api_pid"] and first["api_pid"] > 0
    for fig in (first, second):
        assert fig["baseline"] > 0 and max(fig["rss_peak"]) >= fig["baseline"]
        assert fig["growth_over_baseline_bytes"] == max(fig["rss_peak"]) - fig["baseline"]
        assert fig["growth_over_baseline_ratio"] == fig["growth_over_baseline_bytes"] / fig["file_bytes"]


def test_bench_logs_refuses_an_unknown_encoding(tmp_path):
    res = CliRunner().invoke(app, ["bench", "logs", "--encoding", "protobuf", "--workdir", str(tmp_path)])
    assert res.exit_code == 2 and "--encoding must be json or ros2" in res.output
