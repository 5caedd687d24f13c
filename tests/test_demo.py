"""`prism demo` (the README's main job), shortened to iteration 0: report files, SQLite store, resume."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from services.cli import app


@pytest.mark.g1
@pytest.mark.slow
def test_demo_writes_the_report_and_resumes_without_relabeling(tmp_path: Path, g1_assets: Path) -> None:
    runner = CliRunner()
    first = runner.invoke(app, ["demo", "--out", str(tmp_path), "--iterations", "0", "--json"])
    assert first.exit_code == 0, first.output
    data = json.loads(first.stdout)
    for name in (
        "refine.md",
        "refine.json",
        "refine_curve.png",
        "fig3_safety_score.png",
        "fig4_spatial_map.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    for name in ("reliability.png", "label-cache/labels-v2.sqlite"):
        assert (tmp_path / name).stat().st_size > 0, name
    md = (tmp_path / "refine.md").read_text()
    assert "| PRISM (loss) | 0 |" in md and "Headline (pre-registered)" in md
    rows = data["prism"]
    assert len(rows) == 1 and rows[0]["n_trajectories"] == 3
    assert 0.0 < rows[0]["unsafe_ratio"] < 0.6  # both classes present in the G1 buffer
    assert data["campaign_seeds"] == 2 and len(data["campaigns"]) == 2
    # the two campaigns trained on different trajectories, and were tested on the same states
    a, b = (c["prism"][0] for c in data["campaigns"])
    assert a["n_test"] == b["n_test"]
    assert not set(data["campaign_streams"][0]) & set(data["campaign_streams"][1])
    with sqlite3.connect(tmp_path / "prism.db") as con:
        stored = con.execute("SELECT count(*) FROM labels").fetchone()[0]
        campaigns = con.execute("SELECT count(*) FROM campaigns").fetchone()[0]
    with sqlite3.connect(tmp_path / "label-cache" / "labels-v2.sqlite") as con:
        distinct = con.execute("SELECT count(*) FROM labels").fetchone()[0]
    # every label was computed once: the second campaign's validation and test labels came from the
    # cache, though each stored campaign holds its own copy
    assert campaigns == 2 and distinct == data["labels_computed"] > 0 and stored > distinct

    again = runner.invoke(app, ["demo", "--out", str(tmp_path), "--iterations", "0", "--json"])
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["labels_computed"] == 0
