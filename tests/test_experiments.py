"""Experiments and learning CLI on block_brake: files written, tables filled, label cache reused."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from prism_core.campaign import scenario_config
from prism_core.cli import app
from prism_core.experiments.refine import refine
from prism_core.monitor import Monitor

runner = CliRunner()
SMALL = dict(iterations=1, n_test=6, n_val=2)


def test_refine_writes_table_i_and_figures_and_reuses_the_cache(tmp_path):
    cfg = scenario_config("block_brake", **SMALL)
    cache = tmp_path / "cache"
    data = refine(cfg, tmp_path / "a", cache_dir=cache)
    for f in (
        "refine.json",
        "refine.md",
        "refine_curve.png",
        "fig3_safety_score.png",
        "fig4_spatial_map.png",
        "refine_monitor.pt",
    ):
        assert (tmp_path / "a" / f).is_file(), f
    saved = json.loads((tmp_path / "a" / "refine.json").read_text())
    assert [r["iteration"] for r in saved["prism"]] == [0, 1]
    names = [b["name"] for b in saved["baselines"]]
    assert names[1] == "6 Traj."  # matched exposure: n0 + K n_i
    # matched volume: uniform buffer at least as large as PRISM's final one
    assert saved["baselines"][0]["n_labels"] >= saved["prism"][-1]["n_labels"]
    md = (tmp_path / "a" / "refine.md").read_text()
    assert "| PRISM (loss) | 1 |" in md and "Headline" in md
    assert data["labels_computed"] > 0
    again = refine(cfg, tmp_path / "b", cache_dir=cache)
    assert again["labels_computed"] == 0  # every label came from the cache
    assert again["prism"] == data["prism"]
    assert Monitor.load(tmp_path / "a" / "refine_monitor.pt").scenario == "block_brake"


def test_cli_train_calibrate_and_errors(tmp_path):
    cache = str(tmp_path / "cache")
    m = tmp_path / "m.pt"
    res = runner.invoke(
        app,
        [
            "train",
            "--scenario",
            "block_brake",
            "--seeds",
            "100:110",
            "--out",
            str(m),
            "--onnx",
            str(tmp_path / "m.onnx"),
            "--cache",
            cache,
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout[res.stdout.index("{") :])
    assert out["onnx_max_abs_diff"] <= 1e-5 and out["n_train"] > 0
    res = runner.invoke(
        app,
        [
            "calibrate",
            str(m),
            "--scenario",
            "block_brake",
            "--seeds",
            "500:540",
            "--epsilon",
            "0.1",
            "--delta",
            "0.1",
            "--unit",
            "state",
            "--cache",
            cache,
            "--json",
            "--out",
            str(tmp_path / "mc.pt"),
        ],
    )
    assert res.exit_code == 0, res.output
    cal = json.loads(res.stdout[res.stdout.index("{") :])
    assert cal["false_safe_bound"] <= 0.1 and cal["unit"] == "state"
    assert Monitor.load(tmp_path / "mc.pt").alpha == pytest.approx(cal["alpha"])
    # the default unit is the trajectory; only 13 of these 40 have unsafe states, so ε = δ = 0.2 (needs 8)
    base = ["calibrate", str(m), "--scenario", "block_brake", "--seeds", "500:540", "--cache", cache]
    res = runner.invoke(app, [*base, "--epsilon", "0.2", "--delta", "0.2", "--json"])
    assert res.exit_code == 0, res.output
    cal = json.loads(res.stdout[res.stdout.index("{") :])
    assert (cal["unit"], cal["guarantee"]) == ("trajectory", "mean") and cal["false_safe_bound"] <= 0.2
    res = runner.invoke(app, [*base, "--epsilon", "0.1", "--delta", "0.1"])
    assert res.exit_code == 2 and "needs at least 22" in " ".join(res.output.split())
    res = runner.invoke(
        app, ["calibrate", str(m), "--scenario", "block_brake", "--seeds", "500:501", "--cache", cache]
    )
    assert res.exit_code == 2 and "needs at least" in res.output
    res = runner.invoke(app, ["calibrate", str(m), "--scenario", "g1_conveyor", "--cache", cache])
    assert res.exit_code == 2 and "not 'g1_conveyor'" in res.output
    res = runner.invoke(
        app,
        [
            "experiment",
            "refine",
            "--scenario",
            "block_brake",
            "--out",
            str(tmp_path / "r"),
            "--compare",
            "bogus",
        ],
    )
    assert res.exit_code == 2 and "bogus" in res.output
    res = runner.invoke(app, ["experiment", "alpha", "--scenario", "nope", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "unknown scenario" in res.output
