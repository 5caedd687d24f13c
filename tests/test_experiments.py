"""Experiments and learning CLI on block_brake: files written, tables filled, label cache reused."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from prism_core.campaign.config import scenario_config
from prism_core.cli import app
from prism_core.experiments.refine import refine
from prism_core.learning.monitor import Monitor

runner = CliRunner()
SMALL = dict(iterations=1, n_test=6, n_val=2)


@pytest.mark.slow  # a whole (small) refinement campaign, twice: ~16 s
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


@pytest.mark.slow  # label, train and calibrate through the CLI: ~18 s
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


def _json(res) -> dict:
    return json.loads(res.stdout[res.stdout.index("{") :])


def test_cli_train_fits_and_stores_the_calibration_map_and_calibrate_uses_it(tmp_path):
    cache = str(tmp_path / "cache")
    m, png = tmp_path / "m.pt", tmp_path / "m_reliability.png"
    base = ["train", "--scenario", "block_brake", "--seeds", "100:110", "--cache", cache, "--json"]
    res = runner.invoke(app, [*base, "--val-seeds", "300:310", "--out", str(m), "--reliability", str(png)])
    assert res.exit_code == 0, res.output
    summary = _json(res)["calibration"]
    assert summary["n_validation_trajectories"] == 10 and summary["n_folds"] == 5
    assert summary["validation_ece_calibrated"] <= summary["validation_ece_raw"]
    assert "validation ECE" in res.stderr and "calibrated scale" in res.stderr
    mon = Monitor.load(m)  # the map chosen on validation is the one in the file
    assert mon.calibration.to_dict() == summary["map"] and mon.calibration.fitted_on.startswith("validation")
    assert not mon.calibration.is_identity
    assert mon.alpha == pytest.approx(summary["alpha_calibrated"])
    assert mon.metrics["reliability"]["map"] == summary["map"]
    assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG"
    # without validation seeds the map stays identity, and the command says so
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "plain.pt")])
    assert res.exit_code == 0 and "stays identity" in " ".join(res.stderr.split())
    assert Monitor.load(tmp_path / "plain.pt").calibration.is_identity
    res = runner.invoke(app, [*base, "--val-seeds", "105:120", "--out", str(tmp_path / "x.pt")])
    assert res.exit_code == 2 and "share seed" in res.output
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "x.pt"), "--reliability", str(png)])
    assert res.exit_code == 2 and "needs --val-seeds" in res.output
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "x.pt"), "--label-smoothing", "1.5"])
    assert res.exit_code == 2 and "label_smoothing" in res.output
    # calibrate certifies α on the calibrated scale; --map-seeds refits the map on other seeds
    cal = ["calibrate", str(m), "--scenario", "block_brake", "--seeds", "500:540", "--cache", cache]
    cal += ["--epsilon", "0.2", "--delta", "0.2", "--json"]
    res = runner.invoke(app, cal)
    assert res.exit_code == 0, res.output
    got = _json(res)
    assert got["scale"] == "calibrated" and got["calibration_map"] == summary["map"]
    refit_png = tmp_path / "refit.png"
    refit = ["--map-seeds", "300:320", "--reliability", str(refit_png), "--out", str(m)]
    res = runner.invoke(app, [*cal, *refit])
    assert res.exit_code == 0, res.output
    got = _json(res)
    again = Monitor.load(m)
    assert again.calibration.to_dict() == got["calibration_map"] != summary["map"]
    assert again.alpha == pytest.approx(got["alpha"]) and refit_png.is_file()
    assert again.metrics["reliability"]["n_validation_trajectories"] == 20
    res = runner.invoke(app, [*cal, "--map-seeds", "530:550"])
    assert res.exit_code == 2 and "share seed" in res.output
    res = runner.invoke(app, ["calibrate", str(tmp_path / "plain.pt"), *cal[2:]])
    assert res.exit_code == 0 and _json(res)["scale"] == "raw" and "no calibration map" in res.stderr


def test_overconfidence_compares_recipes_paired_with_the_default(tmp_path, monkeypatch):
    from prism_core.experiments import overconfidence as oc

    recipes = {"default": {}, "label smoothing 0.1": {"label_smoothing": 0.1}}
    monkeypatch.setattr(oc, "RECIPES", recipes)  # two of the six recipes: the test stays small
    cfg = scenario_config("block_brake", n_val=3, n_test=4)
    data = oc.overconfidence(cfg, tmp_path / "o", cache_dir=tmp_path / "cache", n_train=6)
    default, smooth = data["rows"]
    assert default["ece_raw_minus_default"] is None and smooth["monitor"]["label_smoothing"] == 0.1
    d = smooth["ece_raw_minus_default"]
    assert d["ci"][0] <= d["estimate"] <= d["ci"][1]
    assert d["estimate"] == pytest.approx(smooth["ece_raw"]["estimate"] - default["ece_raw"]["estimate"])
    md = (tmp_path / "o" / "overconfidence.md").read_text()
    assert "| label smoothing 0.1 |" in md and "(paired)" in md
    assert (tmp_path / "o" / "reliability.png").is_file() and "![reliability](reliability.png)" in md


@pytest.mark.slow  # two whole (small) campaigns
def test_refine_repeats_campaigns_on_one_shared_test_set(tmp_path):
    cfg = scenario_config("block_brake", **SMALL)
    data = refine(cfg, tmp_path / "r", cache_dir=tmp_path / "cache", campaign_seeds=2, n_boot=300)
    assert data["campaign_seeds"] == 2 and len(data["campaigns"]) == 2
    s0, s1 = data["campaign_streams"]
    assert not set(s0) & set(s1)  # distinct training streams
    n_tests = {c["prism"][-1]["n_test"] for c in data["campaigns"]}
    assert len(n_tests) == 1  # one shared test set
    for entry in data["summary"]:
        assert len(entry["unsafe_acc"]["per_campaign"]) == 2
        lo, hi = entry["safe_acc"]["ci"]
        assert lo <= entry["safe_acc"]["mean"] <= hi
    h = data["headline"]["unsafe_acc"]
    assert data["headline"]["chosen_on"] == "validation"
    assert len(h["per_campaign"]) == 2 and h["ratio"] > 0
    row = data["prism"][-1]
    assert row["ci_method"] == "trajectory-bootstrap" and row["auroc_ci"] is not None
    assert 0 < data["calibration"]["alpha_calibrated"]["mean"] < 1
    risk = data["risk"]
    assert risk["n_pairs"] == 2 * cfg.iterations
    csv = (tmp_path / "r" / "risk_labels.csv").read_text().splitlines()
    assert csv[0].split(",")[:2] == ["campaign", "monitor_iteration"] and len(csv) > 1
    assert all(float(line.split(",")[6]) > 0 for line in csv[1:])  # every label's proposal density
    md = (tmp_path / "r" / "refine.md").read_text()
    assert "Headline (pre-registered)" in md and "Risk at the button" in md
    assert (tmp_path / "r" / "reliability.png").stat().st_size > 0
    saved = Monitor.load(tmp_path / "r" / "refine_monitor.pt")
    assert saved.alpha == pytest.approx(data["calibration"]["alpha_calibrated"]["per_campaign"][0])


def test_cli_refine_rejects_a_bad_number_of_campaigns(tmp_path):
    res = runner.invoke(
        app,
        [
            "experiment",
            "refine",
            "--scenario",
            "block_brake",
            "--out",
            str(tmp_path),
            "--campaign-seeds",
            "0",
        ],
    )
    assert res.exit_code == 2 and "--campaign-seeds" in res.output


@pytest.mark.slow  # every step of the one command on block_brake at a toy size: ~40 s
def test_regenerate_writes_the_docs_results_layout_and_times_each_step(tmp_path):
    from prism_core.experiments.regenerate import regenerate

    out = tmp_path / "results"
    rec = regenerate(
        out,
        cache_dir=out / ".cache",
        scenarios=["block_brake"],
        campaign_seeds=2,
        iterations=1,
        compare_campaigns=1,
        n_train=4,
        overrides=SMALL,
    )
    # the folders docs/results/ holds; Table V has no stand-in logs for block_brake, so no real step
    assert [(s["step"], s["out"]) for s in rec["steps"]] == [
        ("vstop", "block_brake_vstop"),
        ("refine", "block_brake_campaigns"),
        ("dr", "block_brake_ablations"),
        ("stride", "block_brake_ablations"),
        ("alpha", "block_brake_ablations"),
        ("overconfidence", "block_brake_overconfidence"),
    ]
    for f in (
        "block_brake_vstop/vstop.json",
        "block_brake_vstop/vstop_curves.png",
        "block_brake_campaigns/refine.json",
        "block_brake_ablations/dr.md",
        "block_brake_ablations/stride.json",
        "block_brake_ablations/alpha_sweep.png",
        "block_brake_overconfidence/overconfidence.json",
        "block_brake_overconfidence/seed1/overconfidence.json",
    ):
        assert (out / f).is_file(), f
    camp = json.loads((out / "block_brake_campaigns/refine.json").read_text())
    assert len(camp["campaigns"]) == 2 and camp["config"]["n_val"] == SMALL["n_val"]
    # Table I's campaigns are the V_stop study's `loss` campaigns (same seeds, labels, monitors)
    study = json.loads((out / "block_brake_vstop/vstop.json").read_text())
    loss0 = study["rows"]["loss/0"]
    assert [r["n_rollouts"] for r in camp["prism"]] == [r["n_rollouts"] for r in loss0]
    assert [r["unsafe_acc"] for r in camp["prism"]] == [r["unsafe_acc"] for r in loss0]
    # the second overconfidence seed is its own campaign seed, so its nets differ from the first's
    s0 = json.loads((out / "block_brake_overconfidence/overconfidence.json").read_text())
    s1 = json.loads((out / "block_brake_overconfidence/seed1/overconfidence.json").read_text())
    assert s0 != s1
    saved = json.loads((out / "regenerate.json").read_text())
    assert saved["wall_seconds"] >= sum(s["wall_seconds"] for s in saved["steps"]) - 1.0
    assert saved["provenance"]["libraries"]["mujoco"]
    md = (out / "regenerate.md").read_text()
    assert "Finished" in md and "| block_brake | overconfidence | `block_brake_overconfidence/` |" in md


def test_regenerate_cli_rejects_unknown_steps_and_a_used_fresh_cache(tmp_path):
    res = runner.invoke(app, ["experiment", "regenerate", "--out", str(tmp_path), "--steps", "refine,tables"])
    assert res.exit_code != 0 and "'tables'" in res.output and "overconfidence" in res.output
    (tmp_path / ".cache").mkdir()
    res = runner.invoke(app, ["experiment", "regenerate", "--out", str(tmp_path), "--fresh-cache"])
    assert res.exit_code != 0 and "exists" in res.output
    assert not (tmp_path / "regenerate.json").exists()  # nothing ran


def test_refine_set_overrides_any_campaign_setting_and_names_a_bad_one(tmp_path):
    from prism_core.cli.learn_cmd import parse_settings

    assert parse_settings(["beta=0.6", "monitor.label_smoothing=0.05", "acquisition=margin"]) == {
        "beta": 0.6,
        "monitor": {"label_smoothing": 0.05},
        "acquisition": "margin",
    }
    base = ["experiment", "refine", "--scenario", "block_brake", "--out", str(tmp_path / "r")]
    res = runner.invoke(app, [*base, "--set", "nosuch_field=1"])
    assert res.exit_code == 2 and "nosuch_field" in res.output
    res = runner.invoke(app, [*base, "--set", "beta"])
    assert res.exit_code == 2 and "FIELD=VALUE" in res.output
    res = runner.invoke(app, [*base, "--set", "beta=1.5"])  # out of range: pydantic's bound, named
    assert res.exit_code == 2 and "beta" in res.output
    assert not (tmp_path / "r").exists()  # nothing ran


@pytest.mark.slow  # one small campaign: ~10 s
def test_refine_set_reaches_the_campaign(tmp_path):
    out = tmp_path / "r"
    res = runner.invoke(
        app,
        [
            "experiment", "refine", "--scenario", "block_brake", "--iterations", "1", "--n-test", "6",
            "--set", "n_val=2", "--set", "beta=0.7", "--set", "monitor.label_smoothing=0.05",
            "--out", str(out), "--cache", str(tmp_path / "cache"), "--json",
        ],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    cfg = json.loads((out / "refine.json").read_text())["config"]
    assert cfg["beta"] == 0.7 and cfg["n_val"] == 2 and cfg["monitor"]["label_smoothing"] == 0.05
    assert cfg["delta"] == scenario_config("block_brake").delta  # the rest stays the scenario's
