"""`prism experiment real` on block_brake: stand-in robot logs through MCAP, PRISM vs uniform, held out."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from prism_core.cli import app
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.logs.convert import import_log
from prism_core.scenarios import get_scenario

runner = CliRunner()


@pytest.mark.slow  # PRISM and uniform campaigns end to end
def test_experiment_real_writes_table_v_from_mcap_logs(tmp_path):
    out = tmp_path / "real"
    args = [
        "experiment",
        "real",
        "--scenario",
        "block_brake",
        "--out",
        str(out),
        "--cache",
        str(tmp_path / "cache"),
        "--iterations",
        "1",
        "--n0",
        "2",
        "--n-i",
        "1",
        "--n-val",
        "1",
        "--n-test",
        "2",
        "--nthread",
        "1",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    for f in ("real.json", "real.md", "real_accuracy.png"):
        assert (out / f).is_file(), f
    data = json.loads((out / "real.json").read_text())
    keys = [x["key"] for x in data["logs"]]
    assert len(keys) == 1 + 2 + 2 + 1 and all(k.startswith("up:") for k in keys)
    assert {x["encoding"] for x in data["logs"]} == {"ros2", "json"}
    # the campaign ran on the logs only, and its test set is held-out logs
    assert data["config"]["uploaded"] == keys
    assert data["test_logs"] == keys[1:3]
    assert [r["iteration"] for r in data["prism"]] == [0, 1]
    assert data["prism"][-1]["n_test"] > 0 and data["baselines"]
    assert data["baselines"][-1]["n_trajectories"] == data["prism"][-1]["n_trajectories"] == 3
    md = (out / "real.md").read_text()
    assert "| PRISM | 1 |" in md and "Traj. |" in md and "masses ×1.08" in md

    # the MCAP files are real robot logs: they import on their own, with the shifted dynamics in them
    sc = get_scenario("block_brake")
    first = out / "logs" / data["logs"][0]["file"]
    traj, summary = import_log(first, sc, {})
    assert len(traj) == data["logs"][0]["states"] and summary.encoding == data["logs"][0]["encoding"]
    assert str(TrajectoryKey.of_upload(traj)) == keys[0]  # an upload is named by its content
    nominal = sc.nominal(data["logs"][0]["seed"])
    assert len(traj) != len(nominal) or abs(traj.physics - nominal.physics).max() > 1e-3

    again = runner.invoke(app, args)  # labels come from the cache on a rerun
    assert again.exit_code == 0, again.output
    assert json.loads((out / "real.json").read_text())["labels_computed"] == 0
