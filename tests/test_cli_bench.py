"""`prism bench rollouts` reports its figures (values are machine-dependent: nothing timed is asserted)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from prism_core.cli import app

runner = CliRunner()


def test_bench_rollouts_json_has_the_figures():
    res = runner.invoke(app, ["bench", "rollouts", "--scenario", "block_brake", "--states", "40", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    for key in (
        "bare_steps_per_s",
        "labeling_steps_per_s",
        "rollouts_per_s",
        "steps_per_rollout",
        "controller_time_share",
        "peak_rss_mb",
        "efficiency_ratio",
        "shares",
    ):
        assert key in r, key
    assert r["states"] == 40
    assert r["efficiency_ratio"] > 0
    assert r["steps_to_decision_per_rollout"] <= r["steps_per_rollout"] <= r["t_max_steps"]
    assert abs(sum(r["shares"].values()) - 1.0) < 1e-6


def test_bench_rollouts_table_and_bad_input():
    res = runner.invoke(app, ["bench", "rollouts", "--scenario", "block_brake", "--states", "20"])
    assert res.exit_code == 0, res.output
    assert "efficiency ratio" in res.stdout
    bad = runner.invoke(app, ["bench", "rollouts", "--scenario", "block_brake", "--groups", "3"])
    assert bad.exit_code == 2 and "--groups" in bad.stderr
    unknown = runner.invoke(app, ["bench", "rollouts", "--scenario", "nope"])
    assert unknown.exit_code == 2 and "unknown scenario" in unknown.stderr


def test_bench_nominal_reports_controller_against_physics():
    res = runner.invoke(app, ["bench", "nominal", "--scenario", "block_brake", "--seeds", "0,1", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    assert r["seeds"] == [0, 1] and r["periods"] > 2
    us = r["per_period_us"]
    for key in ("nominal_wall", "nominal_cpu", "physics", "controller_batch1", "controller_batch64_per_row"):
        assert us[key] >= 0, key
    assert us["physics"] > 0 and r["controller_over_physics"] == us["controller_batch1"] / us["physics"]
    table = runner.invoke(app, ["bench", "nominal", "--scenario", "block_brake", "--seeds", "3"])
    assert table.exit_code == 0 and "controller ÷ physics" in table.stdout
    bad = runner.invoke(app, ["bench", "nominal", "--scenario", "block_brake", "--seeds", "a,b"])
    assert bad.exit_code == 2 and "--seeds" in bad.stderr


@pytest.mark.slow  # a block_brake campaign to its first refinement, then its labels four ways
def test_bench_campaign_labels_one_iteration_four_ways(tmp_path, monkeypatch):
    monkeypatch.setenv("PRISM_CACHE", str(tmp_path / "cache"))
    res = runner.invoke(app, ["bench", "campaign", "--scenario", "block_brake", "--rounds", "1", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    assert r["iteration"] == 1 and r["requests"] > 0 and r["trajectories"] >= 1
    assert r["actions"] and all(a.startswith("iteration 1:") for a in r["actions"])
    modes = r["modes"]
    # every way labels every request of the iteration once per round, on the same rollouts
    assert {m["labels"] for m in modes.values()} == {r["requests"]}
    assert modes["campaign"]["steps"] == modes["per_trajectory"]["steps"] == modes["engine_64"]["steps"] > 0
    assert modes["mujoco_rollout"]["steps"] == modes["engine_64"]["steps"]  # the very same steps
    for key in ("campaign_over_engine_64", "per_trajectory_over_engine_64", "engine_64_over_mujoco_rollout"):
        assert r[key] > 0, key
    bad = runner.invoke(app, ["bench", "campaign", "--scenario", "block_brake", "--iteration", "0"])
    assert bad.exit_code == 2 and "--iteration" in bad.stderr
