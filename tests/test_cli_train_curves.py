"""`prism train` reports the monitor's per-epoch losses: in its JSON, its text and the monitor file."""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

from prism_core.cli import app
from prism_core.cli.training_curves import BARS, sparkline
from prism_core.learning.monitor import Monitor

runner = CliRunner()
# block_brake seeds 0-3, every state: ~40 unsafe states, enough for a held-out split (early stopping)
TRAIN = ["train", "--scenario", "block_brake", "--seeds", "0:4", "--stride", "1"]


def test_prism_train_writes_and_prints_the_training_curves(tmp_path):
    cache, m = str(tmp_path / "cache"), tmp_path / "m.pt"
    res = runner.invoke(app, [*TRAIN, "--cache", cache, "--out", str(m), "--json"])
    assert res.exit_code == 0, res.output
    (member,) = json.loads(res.stdout[res.stdout.index("{") :])["training"]
    train, held = member["train_loss"], member["holdout_loss"]
    assert member["epochs"] == len(train) == len(held) and 1 <= member["best_epoch"] <= member["epochs"]
    assert held[member["best_epoch"] - 1] == min(held) and train[0] > train[-1]
    # the file carries the same curves as its metadata
    mon = Monitor.load(m)
    assert mon.metrics["curves"] == {"train_loss": [train], "holdout_loss": [held]}
    assert mon.metrics["best_epoch"] == [member["best_epoch"]]

    res = runner.invoke(app, [*TRAIN, "--cache", cache, "--out", str(tmp_path / "again.pt")])
    assert res.exit_code == 0, res.output
    line = next(x for x in res.stdout.splitlines() if x.strip().startswith("member 0:"))
    # the same data and seed: the same epochs, best epoch and curves, in words and as sparklines
    assert f"member 0: {member['epochs']} epochs, best epoch {member['best_epoch']} " in line
    assert f"train loss {train[0]:.4f} {sparkline(train)} {train[-1]:.4f}" in line
    assert f"held-out {held[0]:.4f} {sparkline(held)} {held[-1]:.4f}" in line
    assert re.search(f"[{BARS}]{{10,}}", line)


def test_a_sparkline_bins_long_curves_and_marks_the_extremes():
    falling = [1.0 / (1 + e) for e in range(200)]
    line = sparkline(falling, width=30)
    assert len(line) == 30 and line[0] == BARS[-1] and line[-1] == BARS[0]
    assert list(line) == sorted(line, reverse=True)  # a falling curve never rises
    assert sparkline([0.3, 0.3]) == BARS[0] * 2 and sparkline([]) == ""
    assert sparkline([0.1, 1.0, 100.0]) == BARS[0] + BARS[2] + BARS[-1]  # log scale: 1 is a third up
