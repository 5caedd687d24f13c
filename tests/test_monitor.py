"""Monitor: learns a known boundary, is deterministic, saves/loads, exports an equal ONNX graph."""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from prism_core.deploy.features_graph import check_features_onnx, export_features_onnx
from prism_core.errors import InputError
from prism_core.learning.losses import bce, class_weights, smoothed_targets
from prism_core.learning.metrics import evaluate
from prism_core.learning.monitor import Monitor, MonitorConfig, train_monitor

NAMES = ["a", "b", "c"]


def _data(n: int, seed: int, unsafe_frac: float = 0.15):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3)) * np.array([1.0, 2.0, 50.0]) + np.array([0, 0, 300.0])
    # unsafe: a disc in (a, b); c is an irrelevant feature with a large offset and scale
    r = np.quantile(np.hypot(x[:, 0], x[:, 1] / 2), unsafe_frac)
    y = np.hypot(x[:, 0], x[:, 1] / 2) > r
    return x, y


def _train(seed=0, members=1, n=1500):
    x, y = _data(n, 1)
    return train_monitor(
        x,
        y,
        feature_names=NAMES,
        scenario="toy",
        scenario_version="1",
        config=MonitorConfig(seed=seed, members=members),
    )


def test_class_weights_balance_the_classes():
    y = np.array([True] * 9 + [False])
    w = class_weights(y)
    assert w[y].sum() == pytest.approx(w[~y].sum()) == pytest.approx(5.0)


def test_bce_is_the_per_state_residual():
    assert bce(np.array([0.5]), np.array([1]))[0] == pytest.approx(np.log(2))
    assert bce(np.array([0.99]), np.array([1]))[0] < bce(np.array([0.99]), np.array([0]))[0]


def test_learns_a_rare_unsafe_region_on_fresh_data():
    mon = _train()
    x, y = _data(3000, 99)
    m = evaluate(mon.predict(x), y, 0.5)
    # the disc is learnable with a 64x64 MLP; class weights keep the rare class from being ignored
    assert m.unsafe_acc > 0.85 and m.safe_acc > 0.85 and m.auroc > 0.95
    v = mon.predict(x)
    assert v.min() >= 0.0 and v.max() <= 1.0
    assert np.array_equal(mon.decide(x), v >= 0.5)


def test_same_seed_same_monitor_other_seed_other_monitor():
    x, _ = _data(200, 5)
    a, b, c = _train(0, n=400), _train(0, n=400), _train(1, n=400)
    assert np.array_equal(a.predict(x), b.predict(x))
    assert not np.array_equal(a.predict(x), c.predict(x))


def test_save_load_roundtrip_keeps_everything(tmp_path):
    mon = _train(members=2, n=400)
    mon.alpha = 0.53
    path = mon.save(tmp_path / "m.pt")
    back = Monitor.load(path)
    x, _ = _data(100, 3)
    assert np.array_equal(back.predict(x), mon.predict(x))
    assert back.feature_names == NAMES and back.scenario == "toy" and back.scenario_version == "1"
    assert back.alpha == 0.53 and back.metrics["n_train"] == 400
    assert np.array_equal(back.standardizer.mean, mon.standardizer.mean)
    assert (back.disagreement(x) > 0).any()
    assert np.array_equal(Monitor.from_bytes(mon.to_bytes()).predict(x), mon.predict(x))


def test_onnx_export_matches_torch_with_dynamic_batch(tmp_path):
    import onnxruntime as ort

    mon = _train(members=2, n=400)
    path = export_features_onnx(mon, tmp_path / "m.onnx")
    x, _ = _data(37, 4)
    assert check_features_onnx(mon, path, x) <= 1e-5
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for n in (1, 5):
        out = sess.run(None, {"features": x[:n].astype(np.float32)})[0]
        assert out.shape == (n, 1)


def test_bad_inputs_are_named():
    mon = _train(n=200)
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        mon.predict(np.zeros((2, 4)))
    with pytest.raises(InputError, match="NaN"):
        mon.predict(np.full((1, 3), np.nan))
    with pytest.raises(InputError, match="at least 4"):
        train_monitor(
            np.zeros((2, 3)),
            np.array([True, False]),
            feature_names=NAMES,
            scenario="toy",
            scenario_version="1",
        )
    with pytest.raises(InputError, match="hidden"):
        MonitorConfig(hidden=())
    with pytest.raises(InputError, match="label_smoothing"):
        MonitorConfig(label_smoothing=1.0)


def test_load_rejects_a_foreign_file(tmp_path):
    p = tmp_path / "x.pt"
    p.write_bytes(b"not a monitor")
    with pytest.raises(InputError, match="not a PRISM monitor"):
        Monitor.load(p)


def test_features_that_overflow_the_nets_are_an_input_error() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 3))
    mon = train_monitor(x, x[:, 0] > 0, feature_names=["a", "b", "c"], scenario="t", scenario_version="1",
                        config=MonitorConfig(max_epochs=2))  # fmt: skip
    with pytest.raises(InputError, match="not finite for 1 of 2 states"):
        mon.predict(np.array([[0.0, 0.0, 0.0], [1e300, -1e300, 1e300]]))


def _noisy(n: int, seed: int):
    """Known answer: P(safe | x) = sigmoid(4 x_0); x_1 is noise."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 2))
    p = 1.0 / (1.0 + np.exp(-4.0 * x[:, 0]))
    return x, rng.random(n) < p, p


def test_label_smoothing_bounds_the_outputs_and_reduces_overconfidence():
    x, y, _ = _noisy(800, 0)
    xt, _, pt = _noisy(4000, 1)

    def fit(eps: float) -> np.ndarray:
        # no early stopping: the net overfits the noisy labels, as a long-trained monitor does
        cfg = MonitorConfig(seed=0, label_smoothing=eps, max_epochs=100, patience=100)
        return train_monitor(x, y, feature_names=["a", "b"], scenario="toy", scenario_version="1",
                             config=cfg).predict(xt)  # fmt: skip

    def overconfidence(v: np.ndarray) -> float:  # how far V̂ reaches beyond the true P, on average
        return float(np.mean(np.maximum(0.0, np.abs(v - 0.5) - np.abs(pt - 0.5))))

    hard = fit(0.0)
    assert hard.min() < 0.01 and hard.max() > 0.99
    for eps in (0.1, 0.2):
        soft = fit(eps)
        # the loss's optimum for a pure region is the smoothed target ε/2 or 1 − ε/2
        assert eps / 2 - 0.03 < soft.min() and soft.max() < 1 - eps / 2 + 0.03, eps
        assert overconfidence(soft) < 0.5 * overconfidence(hard), eps


def test_smoothed_targets_keep_hard_labels_at_zero():
    y = np.array([True, False, True])
    assert smoothed_targets(y, 0.0).tolist() == [1.0, 0.0, 1.0]
    assert np.allclose(smoothed_targets(y, 0.1), [0.95, 0.05, 0.95])


def _separable(n: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    return x, x[:, 0] + 0.5 * x[:, 1] > -0.8  # a half-plane: unsafe on one side, a margin-free line


def test_training_curves_per_member_follow_early_stopping(tmp_path):
    x, y = _separable(300, 4)
    y ^= np.random.default_rng(0).random(y.size) < 0.1  # label noise: the held-out loss turns up
    cfg = MonitorConfig(seed=3, members=2, max_epochs=100, patience=5)
    mon = train_monitor(x, y, feature_names=NAMES, scenario="toy", scenario_version="1", config=cfg)
    m = mon.metrics
    curves = m["curves"]
    assert len(curves["train_loss"]) == len(curves["holdout_loss"]) == len(m["best_epoch"]) == 2
    for i in range(2):
        train, held = curves["train_loss"][i], curves["holdout_loss"][i]
        epochs, best = int(m["epochs"][i]), m["best_epoch"][i]
        assert len(train) == len(held) == epochs <= cfg.max_epochs
        assert 1 <= best <= epochs
        # the kept weights are those of the held-out minimum (up to the 1e-6 an epoch must improve
        # by), and that minimum is the reported holdout_loss
        assert held[best - 1] == pytest.approx(m["holdout_loss"][i], rel=1e-5)
        assert min(held) >= held[best - 1] - 1e-5
        assert all(v > held[best - 1] - 1e-6 for v in held[: best - 1])
        assert train[0] > train[-1] and all(v > 0 for v in train)
        # early stopping ended it `patience` epochs after the best, well before the budget
        assert epochs - best == cfg.patience and epochs < cfg.max_epochs
    # plain lists of floats, in the file too; the same data and seed give the same curves
    assert all(isinstance(v, float) for v in curves["train_loss"][0] + curves["holdout_loss"][0])
    back = Monitor.load(mon.save(tmp_path / "m.pt"))
    assert back.metrics["curves"] == curves and back.metrics["best_epoch"] == m["best_epoch"]
    again = train_monitor(x, y, feature_names=NAMES, scenario="toy", scenario_version="1", config=cfg)
    assert again.metrics["curves"] == curves
    cfg4 = replace(cfg, seed=4)
    other = train_monitor(x, y, feature_names=NAMES, scenario="toy", scenario_version="1", config=cfg4)
    assert other.metrics["curves"] != curves


def test_without_a_held_out_split_the_curve_covers_the_whole_budget():
    x, y = _separable(40, 5)
    y[:] = True
    y[:3] = False  # too few unsafe states for a held-out split: no early stopping
    cfg = MonitorConfig(seed=0, max_epochs=7)
    mon = train_monitor(x, y, feature_names=NAMES, scenario="toy", scenario_version="1", config=cfg)
    assert len(mon.metrics["curves"]["train_loss"][0]) == 7 == mon.metrics["epochs"][0]
    assert mon.metrics["curves"]["holdout_loss"] == [[]] and mon.metrics["best_epoch"] == [0]


def test_on_separable_data_the_training_loss_falls():
    x, y = _separable(600, 4)
    cfg = MonitorConfig(seed=1, max_epochs=15)
    mon = train_monitor(x, y, feature_names=NAMES, scenario="toy", scenario_version="1", config=cfg)
    train = mon.metrics["curves"]["train_loss"][0]
    held = mon.metrics["curves"]["holdout_loss"][0]
    assert len(train) == 15 == len(held)  # still improving at the budget: no early stop
    assert train[0] > 2 * train[-1] and held[0] > held[-1]
    assert sum(b < a for a, b in itertools.pairwise(train)) >= 12  # falling nearly every epoch
