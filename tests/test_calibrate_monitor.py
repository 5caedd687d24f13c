"""Fitting a monitor's calibration map on validation data (what `prism train --val-seeds` does)."""

import numpy as np
import torch
from torch import nn

from prism_core.learning.calibrate_monitor import fit_calibration
from prism_core.learning.monitor import Monitor, Standardizer
from prism_core.learning.reliability import ece

SHARPNESS = 3.0  # the score's logit is 3x the true one: deliberately overconfident


def _overconfident_monitor() -> Monitor:
    """V̂_raw(x) = sigmoid(6 x) while the truth is P(safe | x) = sigmoid(2 x)."""
    net = nn.Sequential(nn.Linear(1, 1))
    with torch.no_grad():
        net[0].weight.fill_(2.0 * SHARPNESS)
        net[0].bias.zero_()
    return Monitor(["x"], "toy", "1", Standardizer(np.zeros(1), np.ones(1)), [net], hidden=())


def _states(n_traj: int, per: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n_traj * per, 1)) * 1.5
    p_true = 1.0 / (1.0 + np.exp(-2.0 * x[:, 0]))
    traj = np.repeat([f"sim-{i}" for i in range(n_traj)], per)
    return x, rng.random(x.shape[0]) < p_true, p_true, traj


def test_the_fitted_map_undoes_a_known_overconfidence(tmp_path):
    mon = _overconfident_monitor()
    xv, yv, _, tv = _states(12, 400, 0)
    vc = fit_calibration(mon, xv, yv, tv)
    assert mon.calibration == vc.choice.map and not mon.calibration.is_identity
    assert vc.n_trajectories == 12 and vc.ece_calibrated < vc.ece_raw
    if mon.calibration.kind == "temperature":  # the known answer: T = 3, no bias
        assert abs(mon.calibration.temperature - SHARPNESS) < 0.3 and abs(mon.calibration.bias) < 0.1
    # fresh states: the calibrated V̂ is closer to the known P(safe | x) and its ECE is lower
    xt, yt, pt, _ = _states(10, 400, 1)
    raw, cal = mon.predict_raw(xt), mon.predict(xt)
    assert np.mean(np.abs(cal - pt)) < 0.03 < np.mean(np.abs(raw - pt))
    assert ece(cal, yt) < 0.5 * ece(raw, yt)
    assert Monitor.load(mon.save(tmp_path / "m.pt")).calibration == mon.calibration
    d = vc.to_dict()
    assert d["validation_ece_raw"] == vc.ece_raw and d["map"]["kind"] == mon.calibration.kind
