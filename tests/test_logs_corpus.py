"""The corpus of logs as independent recorders write them (tests/logs_corpus.py), through the core
reader and through `prism logs import`: the cases marked exact must come back with every message
(no channel dropped) and every field where the file's message definition puts it; the broken ones
are refused naming the problem (exit 2 at the CLI, no file written). The upload route is checked
with the same corpus in tests/services/test_upload_corpus.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from logs_corpus import RATE, Case, N, _x, broken, valid
from typer.testing import CliRunner

from prism_core.cli import app
from prism_core.engine.trajectory import Trajectory
from prism_core.logs import LogFormatError, read_mcap
from prism_core.logs.convert import read_log_for_scenario
from prism_core.scenarios import get_scenario

VALID = {c.name: c for c in valid()}
EXACT = sorted(name for name, c in VALID.items() if c.exact)
BROKEN = {c.name: c for c in broken()}
runner = CliRunner()


def _velocity(i: int) -> float:
    return 0.2 / 50 * math.cos(i / 50) * RATE  # what the corpus' ROS 2 messages carry


@pytest.mark.parametrize("name", EXACT)
def test_every_message_is_read_where_its_definition_puts_it(name: str) -> None:
    log = read_mcap(VALID[name].data, joint_names=["x"], rate_hz=RATE)
    assert log.summary is not None and log.summary.samples == N, log.summary
    np.testing.assert_allclose(log.states.joint_pos[:, 0], [_x(i) for i in range(N)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        log.states.joint_vel[:, 0], [_velocity(i) for i in range(N)], rtol=0, atol=1e-12
    )
    assert not any("ignored" in n for n in log.summary.notes), log.summary.notes


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_files_are_refused_by_the_reader(name: str) -> None:
    case = BROKEN[name]
    assert case.expect is not None
    with pytest.raises(LogFormatError, match=None) as err:
        read_log_for_scenario(case.data, get_scenario("block_brake"))
    assert case.expect in str(err.value)


def _import(case: Case, tmp_path):
    src = tmp_path / "recorded.mcap"
    src.write_bytes(case.data)
    out = tmp_path / "imported.npz"
    res = runner.invoke(app, ["logs", "import", str(src), "--scenario", "block_brake", "--out", str(out)])
    return res, out


@pytest.mark.parametrize("name", EXACT)
def test_cli_import_reads_the_new_logger_styles_exactly(name: str, tmp_path) -> None:
    case = VALID[name]
    res, out = _import(case, tmp_path)
    assert res.exit_code == 0, res.output
    traj = Trajectory.load(out)
    # the core reader at the scenario's rate is the reference; the upload route stores the same
    ref = read_log_for_scenario(case.data, get_scenario("block_brake"))
    assert len(traj) == len(ref.states) == N // 2  # 3 s of 100 Hz messages on the 50 Hz control grid
    np.testing.assert_allclose(traj.physics[:, 1], ref.states.joint_pos[:, 0], rtol=0, atol=1e-12)
    every_other = [_x(2 * k) for k in range(len(traj))]
    np.testing.assert_allclose(traj.physics[:, 1], every_other, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "name", sorted(n for n in BROKEN if "definition" in n or "message definition" in (BROKEN[n].expect or ""))
)
def test_cli_import_refuses_a_schema_that_is_no_message_definition(name: str, tmp_path) -> None:
    case = BROKEN[name]
    res, out = _import(case, tmp_path)
    assert res.exit_code == 2, res.output
    assert case.expect is not None and case.expect in res.output
    assert not out.exists()
