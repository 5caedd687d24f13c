"""The stoppability monitor V̂(x) ∈ [0, 1]: a small MLP on standardized features.

The raw output is a class-weighted score (both classes weigh the same), not P(safe | x); it reads as
that probability only through the calibration map fitted on validation data (``reliability``).

Training minimises the class-weighted binary cross-entropy of eq. (4): every sample of class c
weighs n / (2 n_c), so both classes carry the same total weight however rare unsafe states are.
With ``label_smoothing`` ε > 0 the targets are y (1 − ε) + ε / 2, which caps how confident the
loss lets the net become (a remedy for overconfidence; 0 by default).
A held-out split (stratified, seeded) stops training when its weighted loss has not improved for
``patience`` epochs; the best weights are kept. Same data + same seed -> the same monitor (torch
runs single-threaded with deterministic kernels).

An ensemble of ``members`` nets, each with its own init and shuffling seed, may be trained; V̂ is
their mean, their spread the label-free "disagreement" score and their mutual information the
epistemic one.

Labels may be k safe of n rollouts per state (``counts``): the loss is then the binomial
likelihood of what was observed, the paper's BCE with the target k / n (``losses.outcome_targets``);
design weights p_nom / q (``weights``) make the objective that of the nominal distribution.

The saved file (``torch.save`` of plain tensors/str/float only, loadable with weights_only=True)
holds everything needed to run the monitor: weights, feature names, scenario name and version,
the standardizer, α and the metrics recorded at training time. Its ONNX graph (standardizer, nets,
sigmoid, ensemble mean and calibration inside, batch dimension dynamic) is ``deploy/features_graph.py``.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from prism_core.errors import InputError
from prism_core.learning.losses import outcome_targets, smoothed_targets
from prism_core.learning.monitor_config import MonitorConfig
from prism_core.learning.reliability import CalibrationMap
from prism_core.provenance import provenance

FILE_FORMAT = "prism-monitor"
FILE_VERSION = 1
#: below this many held-out states of either class, early stopping is off (see _split)
MIN_HOLDOUT_PER_CLASS = 5


@dataclass
class Standardizer:
    """x -> (x - mean) / scale, fitted on training data; constant features get scale 1."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Standardizer:
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        return cls(mean=mean, scale=np.where(std > 1e-8, std, 1.0))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        standardized: np.ndarray = (x - self.mean) / self.scale
        return standardized


def _mlp(n_in: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_in
    for h in hidden:
        layers += [nn.Linear(width, h), nn.Tanh()]
        width = h
    layers.append(nn.Linear(width, 1))  # a logit; the sigmoid is applied by the caller / ONNX graph
    return nn.Sequential(*layers)


@dataclass
class Monitor:
    """A trained monitor: predict V̂ and decide stoppable iff V̂ ≥ α."""

    feature_names: list[str]
    scenario: str
    scenario_version: str
    standardizer: Standardizer
    nets: list[nn.Sequential]
    hidden: tuple[int, ...]
    alpha: float = 0.5
    metrics: dict[str, Any] = field(default_factory=dict)
    #: prism version, git commit and library versions that trained it (prism_core.provenance)
    provenance: dict[str, Any] = field(default_factory=dict)
    #: monotone map raw ensemble mean -> V̂ (identity until one is fitted on validation data)
    calibration: CalibrationMap = field(default_factory=CalibrationMap)

    # -- inference ---------------------------------------------------------------------------

    def _check(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[1] != len(self.feature_names):
            raise InputError(
                f"monitor expects features of shape (N, {len(self.feature_names)}), got {x.shape}"
            )
        if not np.isfinite(x).all():
            raise InputError("monitor features contain NaN or infinite values")
        return x

    def member_scores(self, x: np.ndarray) -> np.ndarray:
        """(members, N) V̂ of every ensemble member."""
        z = torch.as_tensor(self.standardizer(self._check(x)), dtype=torch.float32)
        with torch.no_grad():
            out = np.stack([torch.sigmoid(net(z)).squeeze(1).double().numpy() for net in self.nets])
        bad = ~np.isfinite(out).all(axis=0)
        if bad.any():  # finite features far outside the training range overflow float32
            raise InputError(
                f"monitor output is not finite for {int(bad.sum())} of {bad.size} states "
                f"(first: {int(np.argmax(bad))}): their features lie far outside the training range"
            )
        return out

    def predict_raw(self, x: np.ndarray) -> np.ndarray:
        """The ensemble's mean output before the calibration map."""
        mean: np.ndarray = self.member_scores(x).mean(axis=0)
        return mean

    def predict(self, x: np.ndarray) -> np.ndarray:
        """V̂(x) ∈ [0, 1] for N feature rows (calibrated when a map has been fitted)."""
        return self.calibration.apply(self.predict_raw(x))

    def disagreement(self, x: np.ndarray) -> np.ndarray:
        """Std of the members' V̂ (0 for a single net)."""
        spread: np.ndarray = self.member_scores(x).std(axis=0)
        return spread

    def decide(self, x: np.ndarray, alpha: float | None = None) -> np.ndarray:
        """True where the state is judged stoppable (V̂ ≥ α)."""
        return self.predict(x) >= (self.alpha if alpha is None else alpha)

    # -- persistence -------------------------------------------------------------------------

    def to_payload(self) -> dict[str, Any]:
        return {
            "format": FILE_FORMAT,
            "format_version": FILE_VERSION,
            "feature_names": list(self.feature_names),
            "scenario": self.scenario,
            "scenario_version": self.scenario_version,
            "mean": torch.as_tensor(self.standardizer.mean, dtype=torch.float64),
            "scale": torch.as_tensor(self.standardizer.scale, dtype=torch.float64),
            "hidden": list(self.hidden),
            "alpha": float(self.alpha),
            "metrics": self.metrics,
            "provenance": self.provenance,
            "calibration": self.calibration.to_dict(),
            "nets": [net.state_dict() for net in self.nets],
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        torch.save(self.to_payload(), tmp)
        tmp.replace(path)
        return path

    def to_bytes(self) -> bytes:
        import io

        buf = io.BytesIO()
        torch.save(self.to_payload(), buf)
        return buf.getvalue()

    @classmethod
    def from_payload(cls, p: dict[str, Any], origin: str = "monitor") -> Monitor:
        if p.get("format") != FILE_FORMAT:
            raise InputError(f"{origin} is not a PRISM monitor (format={p.get('format')!r})")
        if p.get("format_version") != FILE_VERSION:
            raise InputError(f"{origin}: unsupported monitor format_version {p.get('format_version')!r}")
        hidden = tuple(int(h) for h in p["hidden"])
        n_in = len(p["feature_names"])
        nets = []
        for sd in p["nets"]:
            net = _mlp(n_in, hidden)
            net.load_state_dict(sd)
            net.eval()
            nets.append(net)
        return cls(
            feature_names=list(p["feature_names"]),
            scenario=p["scenario"],
            scenario_version=p["scenario_version"],
            standardizer=Standardizer(mean=p["mean"].numpy(), scale=p["scale"].numpy()),
            nets=nets,
            hidden=hidden,
            alpha=float(p["alpha"]),
            metrics=dict(p.get("metrics", {})),
            provenance=dict(p.get("provenance", {})),
            # files written before calibration existed carry none: identity
            calibration=CalibrationMap.from_dict(p.get("calibration")),
        )

    @classmethod
    def load(cls, path: str | Path) -> Monitor:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"monitor file not found: {path}")
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for a foreign file
            raise InputError(f"{path} is not a PRISM monitor file: {exc}") from exc
        if not isinstance(payload, dict):
            raise InputError(f"{path} is not a PRISM monitor file")
        return cls.from_payload(payload, origin=str(path))

    @classmethod
    def from_bytes(cls, data: bytes) -> Monitor:
        import io

        try:
            payload = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        except Exception as exc:
            raise InputError(f"bytes are not a PRISM monitor: {exc}") from exc
        return cls.from_payload(payload)

    # -- ONNX --------------------------------------------------------------------------------


def _split(y: np.ndarray, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Stratified train / held-out index split (no held-out part when a class is too rare)."""
    tr, ho = [], []
    idx_by_class = [np.flatnonzero(y == cls) for cls in (False, True)]
    if min(round(holdout * i.size) for i in idx_by_class) < MIN_HOLDOUT_PER_CLASS:
        # a held-out loss over 1-2 unsafe states is noise: early stopping on it stops at random
        # epochs, so train on everything for the full epoch budget instead
        return np.arange(y.size), np.zeros(0, dtype=np.int64)
    for idx in idx_by_class:
        rng.shuffle(idx)
        k = round(holdout * idx.size)
        ho.append(idx[:k])
        tr.append(idx[k:])
    return np.sort(np.concatenate(tr)), np.sort(np.concatenate(ho))


def _fit_net(
    z: np.ndarray, target: np.ndarray, w: np.ndarray, cfg: MonitorConfig, seed: int
) -> tuple[nn.Sequential, dict[str, Any]]:
    rng = np.random.default_rng(seed)
    tr, ho = _split(target >= 0.5, cfg.holdout, rng)
    torch.manual_seed(seed)
    net = _mlp(z.shape[1], cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    zt = torch.as_tensor(z, dtype=torch.float32)
    # smoothed targets in both the training and the held-out loss: early stopping judges the
    # objective being minimised (class weights still follow the hard labels)
    yt = torch.as_tensor(smoothed_targets(target, cfg.label_smoothing), dtype=torch.float32)
    wt = torch.as_tensor(w, dtype=torch.float32)
    lossf = nn.BCEWithLogitsLoss(reduction="none")

    def held_out_loss() -> float:
        if ho.size == 0:
            return math.nan
        with torch.no_grad():
            out = net(zt[ho]).squeeze(1)
            return float((lossf(out, yt[ho]) * wt[ho]).sum() / wt[ho].sum())

    best, best_state, best_epoch, since = math.inf, None, 0, 0
    epoch = 0
    train_curve: list[float] = []
    holdout_curve: list[float] = []
    for epoch in range(1, cfg.max_epochs + 1):
        net.train()
        order = tr[rng.permutation(tr.size)]
        # the epoch's training loss: the weighted objective over all its batches, as they were fitted
        loss_sum, weight_sum = 0.0, 0.0
        for start in range(0, order.size, cfg.batch_size):
            b = torch.as_tensor(order[start : start + cfg.batch_size])
            opt.zero_grad()
            wsum = wt[b].sum()
            loss = (lossf(net(zt[b]).squeeze(1), yt[b]) * wt[b]).sum() / wsum
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * float(wsum)
            weight_sum += float(wsum)
        train_curve.append(_curve_value(loss_sum / weight_sum))
        net.eval()
        val = held_out_loss()
        if ho.size == 0:  # nothing to stop on: train the full budget
            continue
        holdout_curve.append(_curve_value(val))
        if val < best - 1e-6:
            best, best_epoch, since = val, epoch, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    return net, {
        "epochs": float(epoch),
        "best_epoch": float(best_epoch),
        "holdout_loss": float(best) if math.isfinite(best) else math.nan,
        "train_curve": train_curve,
        "holdout_curve": holdout_curve,
    }


def _curve_value(loss: float) -> float:
    # 6 significant digits: a curve stays a few hundred bytes per member in JSON and monitor files
    return float(f"{loss:.6g}")


def train_monitor(
    x: np.ndarray,
    y: np.ndarray,
    *,
    feature_names: list[str],
    scenario: str,
    scenario_version: str,
    config: MonitorConfig | None = None,
    alpha: float = 0.5,
    counts: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> Monitor:
    """Fit the standardizer and the net(s) on (x, y); deterministic in config.seed.

    ``y`` is True = safe, or (with ``counts``) the share of a state's ``counts`` rollouts that were
    safe: the binomial likelihood of what was observed. ``weights`` are design weights (p_nom / q).
    """
    cfg = config or MonitorConfig()
    x = np.asarray(x, dtype=np.float64)
    frac = np.asarray(y, dtype=np.float64)
    # one rollout per state, unweighted: the paper's eq. (4) exactly (and the same data hash)
    hard = counts is None and weights is None and bool(np.all((frac == 0) | (frac == 1)))
    if frac.ndim != 1 or not np.all((frac >= 0) & (frac <= 1)):
        raise InputError("labels must be one value per state in [0, 1] (1 = safe)")
    for name, extra in (("counts", counts), ("weights", weights)):
        if extra is not None and (
            np.shape(extra) != frac.shape or not np.all(np.isfinite(extra)) or np.any(np.asarray(extra) <= 0)
        ):
            raise InputError(f"{name} must be one positive finite value per state")
    y = frac >= 0.5  # the majority outcome: stratifies the held-out split, counts the classes
    if x.ndim != 2 or x.shape[0] != y.shape[0] or x.shape[1] != len(feature_names):
        raise InputError(
            f"training data must be features (N, {len(feature_names)}) and labels (N,), "
            f"got {x.shape} and {y.shape}"
        )
    if x.shape[0] < 4:
        raise InputError(f"need at least 4 labeled states to train a monitor, got {x.shape[0]}")
    if not np.isfinite(x).all():
        raise InputError("training features contain NaN or infinite values")
    if not 0.0 < alpha < 1.0:
        raise InputError(f"alpha must be in (0, 1), got {alpha}")
    _deterministic_torch()
    std = Standardizer.fit(x)
    z = std(x)
    target, w = outcome_targets(frac, counts, weights)
    nets, stats = [], []
    for m in range(cfg.members):
        net, st = _fit_net(z, target, w, cfg, seed=cfg.seed * 1000 + m)
        nets.append(net)
        stats.append(st)
    n_roll = np.ones_like(frac) if counts is None else np.asarray(counts, dtype=np.float64)
    metrics: dict[str, Any] = {
        "n_train": int(x.shape[0]),
        "n_rollouts": round(float(n_roll.sum())),
        "data_sha256": (training_data_hash(x, y) if hard else training_data_hash(x, frac, n_roll, weights)),
        "n_unsafe": int((~y).sum()) if hard else round(float((n_roll * (1 - frac)).sum())),
        "epochs": [s["epochs"] for s in stats],
        "holdout_loss": [s["holdout_loss"] for s in stats],
        "best_epoch": [int(s["best_epoch"]) for s in stats],
        "curves": training_curves(stats),
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()},
    }
    return Monitor(
        feature_names=list(feature_names),
        scenario=scenario,
        scenario_version=scenario_version,
        standardizer=std,
        nets=nets,
        hidden=tuple(cfg.hidden),
        alpha=alpha,
        metrics=metrics,
        provenance=provenance() | {"scenario": scenario, "scenario_version": scenario_version},
    )


def training_curves(stats: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-epoch losses of each ensemble member, as plain lists (index i is epoch i + 1).

    ``train_loss``: the weighted objective over the epoch's batches; ``holdout_loss``: the weighted
    loss on the held-out split after the epoch (empty for a member trained without one, see
    ``_split``). The epoch whose weights were kept is the metrics' ``best_epoch`` (0: no held-out
    split)."""
    return {
        "train_loss": [list(s["train_curve"]) for s in stats],
        "holdout_loss": [list(s["holdout_curve"]) for s in stats],
    }


def training_data_hash(x: np.ndarray, y: np.ndarray, *extra: np.ndarray | None) -> str:
    """sha256 of the training features (float64, row-major) and labels: names the data in a model card.

    Hard labels hash as booleans (the hash of every monitor trained on one rollout per state);
    shares of safe rollouts, rollout counts and design weights hash as float64 after them."""
    h = hashlib.sha256(f"{x.shape[0]}x{x.shape[1]}:".encode())
    h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    if not extra:
        h.update(np.ascontiguousarray(y, dtype=np.bool_).tobytes())
        return h.hexdigest()
    for a in (y, *extra):
        h.update(b"none" if a is None else np.ascontiguousarray(a, dtype="<f8").tobytes())
    return h.hexdigest()


def _deterministic_torch() -> None:
    # 2 cores are shared by the labeling workers; one intra-op thread keeps results bit-identical
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
