"""`prism logs export | inspect | import` on block_brake trajectories and hand-made logs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from logs_fixtures import make_log, mcap_bytes
from typer.testing import CliRunner

from prism_core.cli import app
from prism_core.engine.trajectory import Trajectory
from prism_core.scenarios import get_scenario

runner = CliRunner()


@pytest.fixture(scope="module")
def traj_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("traj") / "seed1.npz"
    get_scenario("block_brake").nominal(seed=1).save(path)
    return str(path)


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_export_inspect_import(traj_file: str, tmp_path, encoding: str) -> None:
    mcap = tmp_path / f"run.{encoding}.mcap"
    scene = tmp_path / "scene.json"
    res = runner.invoke(
        app,
        ["logs", "export", traj_file, "--encoding", encoding, "--out", str(mcap), "--scene-out", str(scene)],
    )
    assert res.exit_code == 0, res.output
    assert f"wrote {mcap} ({encoding}" in res.output

    res = runner.invoke(app, ["logs", "inspect", str(mcap), "--scenario", "block_brake", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    traj = Trajectory.load(traj_file)
    assert summary["joints_matched"] == ["x"] and summary["rate_hz"] == 50.0
    assert summary["samples"] == len(traj) and summary["encoding"] == encoding
    assert [c["topic"] for c in summary["channels_used"]] == ["/joint_states", "/phase"]

    res = runner.invoke(app, ["logs", "inspect", str(mcap)])
    assert res.exit_code == 0 and "joints matched (1): x" in res.stdout

    assert json.loads(scene.read_text()) == traj.scene
    out = tmp_path / "uploaded.npz"
    res = runner.invoke(
        app,
        ["logs", "import", str(mcap), "--scenario", "block_brake", "--scene", str(scene), "--out", str(out)],
    )
    assert res.exit_code == 0, res.output
    back = Trajectory.load(out)
    assert back.source == "uploaded" and back.scene == traj.scene
    np.testing.assert_allclose(back.physics[:, 1], traj.physics[:, 1], atol=1e-12)  # qpos of the block


def test_inspect_lists_extra_joints(tmp_path) -> None:
    path = tmp_path / "robot.mcap"
    path.write_bytes(mcap_bytes(make_log(names=("x", "spare_joint")), "json"))
    res = runner.invoke(app, ["logs", "inspect", str(path), "--scenario", "block_brake"])
    assert res.exit_code == 0, res.output
    assert "extra joints ignored (1): spare_joint" in res.stdout


def test_rejected_file_is_one_line_and_exit_2(tmp_path) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(mcap_bytes(make_log(), "json")[:500])
    res = runner.invoke(app, ["logs", "inspect", str(path)])
    assert res.exit_code == 2
    assert "error:" in res.output and "truncated" in res.output and "Traceback" not in res.output


def test_inspect_names_missing_joints(tmp_path) -> None:
    path = tmp_path / "robot.mcap"
    path.write_bytes(mcap_bytes(make_log(), "ros2"))
    res = runner.invoke(app, ["logs", "inspect", str(path), "--scenario", "block_brake"])
    assert res.exit_code == 2 and "missing joints: the log lacks x" in res.output


def test_export_rejects_unknown_encoding(traj_file: str, tmp_path) -> None:
    res = runner.invoke(
        app, ["logs", "export", traj_file, "--encoding", "protobuf", "--out", str(tmp_path / "a")]
    )
    assert res.exit_code == 2 and "--encoding must be one of json, ros2" in res.output


def test_import_checks_the_scene_and_rate_before_reading(tmp_path) -> None:
    mcap = tmp_path / "run.mcap"
    mcap.write_bytes(mcap_bytes(make_log(n=200, rate=100.0, names=("x",), base=False, phases=False), "json"))
    res = runner.invoke(
        app,
        [
            "logs",
            "import",
            str(mcap),
            "--scenario",
            "block_brake",
            "--out",
            str(tmp_path / "t.npz"),
            "--rate",
            "80",
        ],
    )
    assert res.exit_code == 2 and "rate_hz must be at most 50 Hz" in res.output
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 2 // 3])
    res = runner.invoke(
        app, ["logs", "import", str(cut), "--scenario", "block_brake", "--out", str(tmp_path / "c.npz")]
    )
    assert res.exit_code == 0, res.output
    assert "note: " in res.output and "is truncated" in res.output
