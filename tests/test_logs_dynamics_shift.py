"""The stand-in 'real robot': nominal runs under shifted dynamics, exported as importable logs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from prism_core.cli import app
from prism_core.errors import InputError
from prism_core.experiments.dynamics_shift import (
    DynamicsShift,
    shifted_dynamics,
    shifted_log,
    shifted_nominal,
)
from prism_core.logs.convert import import_log
from prism_core.scenarios import get_scenario


def _fields(model) -> dict[str, np.ndarray]:
    return {
        f: np.array(getattr(model, f))
        for f in (
            "dof_damping",
            "geom_friction",
            "actuator_gainprm",
            "actuator_biasprm",
            "body_mass",
            "body_inertia",
        )
    }


def test_shift_changes_the_model_only_inside_the_block() -> None:
    sc = get_scenario("block_brake")
    before = _fields(sc.model())
    with shifted_dynamics(sc, DynamicsShift(mass=1.5, kd=2.0)):
        inside = _fields(sc.model())
        np.testing.assert_allclose(inside["body_mass"], before["body_mass"] * 1.5)
        brake = sc.model().actuator("brake").id
        assert inside["actuator_gainprm"][brake, 2] == pytest.approx(
            2.0 * before["actuator_gainprm"][brake, 2]
        )
    for f, v in _fields(sc.model()).items():
        np.testing.assert_array_equal(v, before[f], err_msg=f)


def test_shifted_run_differs_from_the_simulator_and_is_reproducible() -> None:
    sc = get_scenario("block_brake")
    shift = DynamicsShift(mass=1.3)
    sim = sc.nominal(seed=4)
    real = shifted_nominal(sc, 4, shift)
    again = shifted_nominal(sc, 4, shift)
    n = min(len(sim), len(real))
    gap = np.abs(real.physics[:n, 1] - sim.physics[:n, 1]).max()  # block position
    print(f"block_brake mass x1.3: max position deviation from the simulator {gap * 1000:.1f} mm")
    assert gap > 1e-4
    np.testing.assert_array_equal(real.physics, again.physics)
    assert real.extra["dynamics_shift"]["mass"] == 1.3
    np.testing.assert_array_equal(sc.nominal(seed=4).physics, sim.physics)  # the simulator is untouched


def test_shifted_log_has_encoder_noise_and_imports() -> None:
    sc = get_scenario("block_brake")
    log, scene = shifted_log(sc, 2, DynamicsShift(joint_noise=0.01))
    clean, _ = shifted_log(sc, 2, DynamicsShift(joint_noise=0.0))
    noise = log.states.joint_pos - clean.states.joint_pos
    assert 0.005 < noise.std() < 0.02
    from logs_fixtures import mcap_bytes

    traj, summary = import_log(mcap_bytes(log, "json"), sc, scene=scene)
    assert traj.source == "uploaded" and summary.samples == len(log)


def test_invalid_shift() -> None:
    with pytest.raises(InputError, match="'mass' must be positive"):
        DynamicsShift(mass=0.0)


def test_cli_writes_logs_and_scenes(tmp_path) -> None:
    res = CliRunner().invoke(
        app,
        [
            "logs",
            "shifted",
            "--scenario",
            "block_brake",
            "--out",
            str(tmp_path),
            "--seeds",
            "2",
            "--first-seed",
            "7",
        ],
    )
    assert res.exit_code == 0, res.output
    for seed in (7, 8):
        scene = json.loads((tmp_path / f"seed_{seed}.scene.json").read_text())
        assert scene["dynamics_shift"]["mass"] == DynamicsShift.mass
        res = CliRunner().invoke(
            app,
            [
                "logs",
                "import",
                str(tmp_path / f"seed_{seed}.mcap"),
                "--scenario",
                "block_brake",
                "--scene",
                str(tmp_path / f"seed_{seed}.scene.json"),
                "--out",
                str(tmp_path / f"{seed}.npz"),
            ],
        )
        assert res.exit_code == 0, res.output


def test_uploaded_stand_in_log_is_labeled_like_a_simulated_trajectory() -> None:
    from logs_fixtures import mcap_bytes

    from prism_core.engine.labeling import label_trajectory
    from prism_core.engine.randomization import DRRanges

    sc = get_scenario("block_brake")
    log, scene = shifted_log(sc, 11, DynamicsShift(joint_noise=0.0))
    traj, _ = import_log(mcap_bytes(log, "ros2"), sc, scene=scene)
    labels = label_trajectory(sc, traj, stride=3, dr=DRRanges(), seed=5)
    rows = traj.physics[[lab.state_index for lab in labels]]
    clear = np.abs(sc.boundary_distance(rows)) > sc.boundary_tolerance(rows)
    truth = sc.true_stoppable(rows)
    got = np.array([lab.safe for lab in labels])
    assert clear.sum() >= 10
    np.testing.assert_array_equal(got[clear], truth[clear])
    assert all(lab.phase in traj.phase_names for lab in labels)
