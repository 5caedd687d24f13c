"""The calibration map: validated, monotone, carried by the monitor file and equal in the ONNX graph."""

import dataclasses

import numpy as np
import pytest

from prism_core.deploy.features_graph import check_features_onnx, export_features_onnx
from prism_core.errors import InputError
from prism_core.learning.monitor import Monitor, MonitorConfig, train_monitor
from prism_core.learning.reliability import CalibrationMap

TEMPERATURE = CalibrationMap(kind="temperature", temperature=2.5, bias=-0.3)
ISOTONIC = CalibrationMap(kind="isotonic", knots_x=(0.05, 0.4, 0.6, 0.97), knots_y=(0.0, 0.2, 0.2, 0.9))


def _monitor() -> tuple[Monitor, np.ndarray]:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(600, 2))
    y = x[:, 0] + 0.3 * rng.normal(size=600) > -0.5
    config = MonitorConfig(seed=0, members=2)
    mon = train_monitor(x, y, feature_names=["a", "b"], scenario="toy", scenario_version="1", config=config)
    return mon, x


def test_identity_leaves_scores_bit_identical():
    p = np.random.default_rng(0).random(50)
    assert np.array_equal(CalibrationMap().apply(p), p)


def test_isotonic_is_linear_interpolation_flat_outside_the_knots():
    p = np.linspace(0, 1, 201)
    want = np.interp(p, ISOTONIC.knots_x, ISOTONIC.knots_y)
    assert np.allclose(ISOTONIC.apply(p), want, atol=1e-12)


def test_temperature_softens_and_keeps_the_order():
    p = np.linspace(0.01, 0.99, 99)
    q = CalibrationMap(kind="temperature", temperature=3.0).apply(p)
    assert np.all(np.diff(q) > 0)
    assert abs(q[0] - 0.5) < abs(p[0] - 0.5) and q[49] == pytest.approx(0.5)


@pytest.mark.parametrize(
    "bad",
    [
        {"kind": "platt"},
        {"kind": "temperature", "temperature": 0.0},
        {"kind": "temperature", "temperature": float("nan")},
        {"kind": "isotonic", "knots_x": (0.1,), "knots_y": (0.2,)},
        {"kind": "isotonic", "knots_x": (0.5, 0.5), "knots_y": (0.1, 0.2)},
        {"kind": "isotonic", "knots_x": (0.1, 0.5), "knots_y": (0.3, 0.2)},
        {"kind": "isotonic", "knots_x": (0.1, 0.5), "knots_y": (0.3, 1.2)},
    ],
)
def test_bad_maps_are_named(bad):
    with pytest.raises(InputError, match="calibration"):
        CalibrationMap(**bad)


@pytest.mark.parametrize("cal", [TEMPERATURE, ISOTONIC], ids=["temperature", "isotonic"])
def test_the_map_travels_with_the_monitor_and_into_onnx(tmp_path, cal):
    mon, x = _monitor()
    raw = mon.predict_raw(x)
    mon.calibration = cal
    assert np.allclose(mon.predict(x), cal.apply(raw))
    again = Monitor.load(mon.save(tmp_path / "m.pt"))
    assert again.calibration == cal and np.array_equal(again.predict(x), mon.predict(x))
    path = export_features_onnx(mon, tmp_path / "m.onnx")
    assert check_features_onnx(mon, path, x, atol=1e-5) <= 1e-5


def test_a_file_without_a_map_loads_as_identity(tmp_path):
    mon, x = _monitor()
    payload = mon.to_payload()
    del payload["calibration"]
    old = Monitor.from_payload(payload)
    assert old.calibration.is_identity and np.array_equal(old.predict(x), mon.predict(x))
    assert dataclasses.replace(ISOTONIC).to_dict() == CalibrationMap.from_dict(ISOTONIC.to_dict()).to_dict()


def test_a_steep_map_scales_the_onnx_tolerance_by_its_slope(tmp_path):
    """Isotonic knots one float32 step apart magnify the nets' float32 rounding; the check allows
    for exactly that magnification."""
    mon, x = _monitor()
    raw = np.sort(mon.predict_raw(x))
    mid = float(raw[raw.size // 2])
    knots_x = (0.0, mid, mid + 1.2e-7, 1.0)
    steep = CalibrationMap(kind="isotonic", knots_x=knots_x, knots_y=(0.0, 0.4, 0.6, 1.0))
    assert steep.max_slope() == pytest.approx(0.2 / 1.2e-7, rel=1e-3)
    assert TEMPERATURE.max_slope() > 1.0 and CalibrationMap().max_slope() == 1.0
    mon.calibration = steep
    path = export_features_onnx(mon, tmp_path / "m.onnx")
    assert check_features_onnx(mon, path, x, atol=1e-5) <= 1e-5 * steep.max_slope()
