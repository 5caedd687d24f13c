"""`prism bench rollouts` reports its figures (values are machine-dependent: nothing timed is asserted)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from prism_core.cli import app

runner = CliRunner()


def test_bench_rollouts_json_has_the_figures():
    res = runner.invoke(app, ["bench", "rollouts", "--scenario", "block_brake", "--states", "40", "--json"])
    assert res.exit_code == 0, res.output
    r = json.loads(res.stdout)
    for key in ("bare_steps_per_s", "labeling_steps_per_s", "rollouts_per_s", "steps_per_rollout",
                "controller_time_share", "peak_rss_mb", "efficiency_ratio", "shares"):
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
