"""A calibration map applied to the monitor's raw output so that V̂ reads as P(safe stop | x).

Class-weighted training shifts the raw ensemble mean away from the posterior, and a net trained to
low loss is overconfident; a monotone map fitted on the validation set corrects both without
changing the ranking (so AUROC and the refinement's ordering are untouched).

The map is plain data (kind + numbers) so that it travels in the monitor file, the ONNX graph and
the model card alike. Both kinds are written in a form that ONNX evaluates with the same few
operators, so the deployed graph and :meth:`CalibrationMap.apply` agree to float rounding:

- ``temperature``: ``sigmoid(logit(p) / T + b)`` (Platt scaling in logit space; ``T > 1`` softens);
- ``isotonic``: a non-decreasing piecewise-linear curve through knots ``(x_i, y_i)``, evaluated as
  ``y_0 + Σ_i (y_{i+1} − y_i) · clip((p − x_i) / (x_{i+1} − x_i), 0, 1)``, which equals linear
  interpolation inside the knots and is flat outside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from prism_core.errors import InputError

CalibrationKind = Literal["identity", "temperature", "isotonic"]
KINDS: tuple[CalibrationKind, ...] = ("identity", "temperature", "isotonic")
#: raw scores are clipped this far inside (0, 1) before the logit, as the ONNX graph does
LOGIT_EPS = 1e-6


@dataclass(frozen=True)
class CalibrationMap:
    """A monotone map raw V̂ -> calibrated V̂ (identity by default)."""

    kind: CalibrationKind = "identity"
    temperature: float = 1.0
    bias: float = 0.0
    knots_x: tuple[float, ...] = ()
    knots_y: tuple[float, ...] = ()
    #: how the map was chosen (e.g. the validation ECE of each candidate); informational
    fitted_on: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"calibration kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise InputError(f"calibration temperature must be finite and > 0, got {self.temperature}")
        if not math.isfinite(self.bias):
            raise InputError(f"calibration bias must be finite, got {self.bias}")
        if self.kind == "isotonic":
            x = np.asarray(self.knots_x, dtype=np.float64)
            y = np.asarray(self.knots_y, dtype=np.float64)
            if x.size < 2 or x.shape != y.shape:
                raise InputError("isotonic calibration needs ≥ 2 knots with as many x as y values")
            if not (np.isfinite(x).all() and np.isfinite(y).all()):
                raise InputError("isotonic calibration knots must be finite")
            if np.any(np.diff(x) <= 0):
                raise InputError("isotonic calibration knots_x must be strictly increasing")
            if np.any(np.diff(y) < 0) or y.min() < 0 or y.max() > 1:
                raise InputError("isotonic calibration knots_y must be non-decreasing within [0, 1]")

    @property
    def is_identity(self) -> bool:
        return self.kind == "identity"

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Calibrated V̂ for raw scores p ∈ [0, 1] (any shape)."""
        p = np.asarray(p, dtype=np.float64)
        if self.kind == "identity":
            return p
        if self.kind == "temperature":
            q = np.clip(p, LOGIT_EPS, 1.0 - LOGIT_EPS)
            z = np.log(q / (1.0 - q)) / self.temperature + self.bias
            calibrated: np.ndarray = 1.0 / (1.0 + np.exp(-z))
            return calibrated
        x = np.asarray(self.knots_x, dtype=np.float64)
        y = np.asarray(self.knots_y, dtype=np.float64)
        ramps = np.clip((p[..., None] - x[:-1]) / np.diff(x), 0.0, 1.0)
        interpolated: np.ndarray = y[0] + ramps @ np.diff(y)
        return interpolated

    def max_slope(self) -> float:
        """The steepest d(calibrated)/d(raw) on [LOGIT_EPS, 1 − LOGIT_EPS]: how much the map
        magnifies a rounding difference of the raw score (isotonic knots may sit one float32
        step apart)."""
        if self.kind == "identity":
            return 1.0
        if self.kind == "isotonic":
            return float(np.max(np.diff(self.knots_y) / np.diff(self.knots_x)))
        z = np.linspace(-1.0, 1.0, 4001) * math.log((1.0 - LOGIT_EPS) / LOGIT_EPS)
        p = 1.0 / (1.0 + np.exp(-z))
        q = self.apply(p)
        return float(np.max(q * (1.0 - q) / (self.temperature * p * (1.0 - p))))

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "temperature": float(self.temperature),
            "bias": float(self.bias),
            "knots_x": [float(v) for v in self.knots_x],
            "knots_y": [float(v) for v in self.knots_y],
            "fitted_on": self.fitted_on,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> CalibrationMap:
        if not d:
            return cls()
        try:
            return cls(
                kind=d.get("kind", "identity"),
                temperature=float(d.get("temperature", 1.0)),
                bias=float(d.get("bias", 0.0)),
                knots_x=tuple(float(v) for v in d.get("knots_x", ())),
                knots_y=tuple(float(v) for v in d.get("knots_y", ())),
                fitted_on=str(d.get("fitted_on", "")),
            )
        except (TypeError, ValueError) as exc:
            raise InputError(f"calibration map is malformed: {exc}") from exc


# -- measuring reliability -----------------------------------------------------------------------

#: equal-width bins of the reliability diagram and of the ECE
N_BINS = 10


def brier(p: np.ndarray, y: np.ndarray) -> float:
    """Mean squared error of V̂ against the outcome (1 = safe)."""
    p, t = np.asarray(p, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return float(np.mean((p - t) ** 2)) if p.size else math.nan


def reliability_bins(p: np.ndarray, y: np.ndarray, n_bins: int = N_BINS) -> dict[str, np.ndarray]:
    """Per equal-width bin of V̂: count, mean V̂, observed safe frequency (NaN for empty bins)."""
    p, t = np.asarray(p, dtype=np.float64), np.asarray(y, dtype=np.float64)
    b = np.clip((p * n_bins).astype(np.int64), 0, n_bins - 1)
    count = np.bincount(b, minlength=n_bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(b, weights=p, minlength=n_bins) / count
        freq = np.bincount(b, weights=t, minlength=n_bins) / count
    return {"edges": np.linspace(0, 1, n_bins + 1), "count": count, "mean_p": mean_p, "freq": freq}


def ece(p: np.ndarray, y: np.ndarray, n_bins: int = N_BINS) -> float:
    """Expected calibration error: Σ_bins (n_b / n) |observed frequency − mean V̂|."""
    r = reliability_bins(p, y, n_bins)
    n = r["count"].sum()
    if n == 0:
        return math.nan
    ok = r["count"] > 0
    return float(np.sum(r["count"][ok] * np.abs(r["freq"][ok] - r["mean_p"][ok])) / n)


# -- fitting maps --------------------------------------------------------------------------------


def _logit(p: np.ndarray) -> np.ndarray:
    q = np.clip(np.asarray(p, dtype=np.float64), LOGIT_EPS, 1.0 - LOGIT_EPS)
    return np.log(q / (1.0 - q))


#: bounds of the fitted temperature: a degenerate fit (one class, or V̂ unrelated to y) stays finite
MIN_TEMPERATURE, MAX_TEMPERATURE = 0.05, 100.0


def fit_temperature(p_raw: np.ndarray, y: np.ndarray, ridge: float = 1e-3) -> CalibrationMap:
    """Platt scaling in logit space: sigmoid(logit(p) / T + b) by Newton's method on the NLL.

    A small ridge keeps the 2×2 Newton system solvable when one class is rare or absent.
    """
    z = _logit(p_raw)
    t = np.asarray(y, dtype=np.float64)
    if z.size == 0:
        raise InputError("fitting a calibration map needs labeled states")

    def nll(a: float, b: float) -> float:
        u = a * z + b  # -log sigmoid(±u), stably
        return float(np.sum(np.logaddexp(0.0, -u) * t + np.logaddexp(0.0, u) * (1 - t)))

    def nll_ridged(a: float, b: float) -> float:
        return nll(a, b) + 0.5 * ridge * ((a - 1.0) ** 2 + b * b)

    a, b = 1.0, 0.0  # start at the identity
    cur = nll_ridged(a, b)
    for _ in range(100):
        s = 0.5 * (1.0 + np.tanh(0.5 * (a * z + b)))  # the sigmoid without overflow
        g = np.array([np.sum((s - t) * z) + ridge * (a - 1.0), np.sum(s - t) + ridge * b])
        w = s * (1.0 - s)
        h = np.array([[np.sum(w * z * z) + ridge, np.sum(w * z)], [np.sum(w * z), np.sum(w) + ridge]])
        step = np.linalg.solve(h, g)
        lam = 1.0
        while lam > 1e-8 and nll_ridged(a - lam * step[0], b - lam * step[1]) > cur:
            lam /= 2  # damped Newton: a full step from far away can overshoot
        a, b = a - lam * step[0], b - lam * step[1]
        new = nll_ridged(a, b)
        if abs(cur - new) < 1e-10 * max(1.0, abs(cur)) or np.max(np.abs(lam * step)) < 1e-10:
            break
        cur = new
    temperature = float(np.clip(1.0 / a, MIN_TEMPERATURE, MAX_TEMPERATURE)) if a > 0 else MAX_TEMPERATURE
    return CalibrationMap(kind="temperature", temperature=temperature, bias=float(np.clip(b, -50, 50)))


def pav(values: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pool-adjacent-violators: the non-decreasing fit of ``values`` (already in x order).

    Returns (block means, block weights, block start indices)."""
    means: list[float] = []
    wts: list[float] = []
    starts: list[int] = []
    for i, (v, w) in enumerate(zip(np.asarray(values, float), np.asarray(weights, float), strict=True)):
        means.append(v)
        wts.append(w)
        starts.append(i)
        while len(means) > 1 and means[-2] > means[-1]:  # merge the violating pair
            w2 = wts[-2] + wts[-1]
            m2 = (means[-2] * wts[-2] + means[-1] * wts[-1]) / w2
            means[-2:], wts[-2:], starts[-2:] = [m2], [w2], [starts[-2]]
    return np.array(means), np.array(wts), np.array(starts, dtype=np.int64)


def fit_isotonic(p_raw: np.ndarray, y: np.ndarray) -> CalibrationMap:
    """Isotonic regression of y on raw V̂ (PAV), as a piecewise-linear map through block centres.

    Knot x = the mean raw score of a PAV block, knot y = its safe frequency; between knots the
    map interpolates linearly (a step function would send a whole block to one value) and it is
    flat outside them.
    """
    p = np.asarray(p_raw, dtype=np.float64)
    t = np.asarray(y, dtype=np.float64)
    if p.size == 0:
        raise InputError("fitting a calibration map needs labeled states")
    ux, inv = np.unique(p, return_inverse=True)  # equal scores must share one value
    cnt = np.bincount(inv).astype(np.float64)
    frac = np.bincount(inv, weights=t) / cnt
    means, _, starts = pav(frac, cnt)
    ends = np.r_[starts[1:], ux.size]
    kx = np.array([np.average(ux[s:e], weights=cnt[s:e]) for s, e in zip(starts, ends, strict=True)])
    ky = np.clip(means, 0.0, 1.0)
    if kx.size < 2:  # one block: a constant map
        kx, ky = np.array([0.0, 1.0]), np.array([ky[0], ky[0]])
    return CalibrationMap(kind="isotonic", knots_x=tuple(kx.tolist()), knots_y=tuple(ky.tolist()))


def fit_map(kind: CalibrationKind, p_raw: np.ndarray, y: np.ndarray) -> CalibrationMap:
    if kind == "identity":
        return CalibrationMap()
    if kind == "temperature":
        return fit_temperature(p_raw, y)
    if kind == "isotonic":
        return fit_isotonic(p_raw, y)
    raise InputError(f"calibration kind must be one of {', '.join(KINDS)}, got {kind!r}")


@dataclass(frozen=True)
class CalibrationChoice:
    """The chosen map and the cross-fitted reliability of every candidate on the validation set."""

    map: CalibrationMap
    scores: dict[str, dict[str, float]]  # kind -> {"ece": ..., "brier": ...}, out-of-fold
    n_folds: int
    #: the chosen kind's out-of-fold calibrated scores, in input order (the honest reliability
    #: diagram of the validation set: each state mapped by a map not fitted on its trajectory)
    out_of_fold: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"chosen": self.map.to_dict(), "cross_fitted": self.scores, "n_folds": self.n_folds}


def choose_map(
    p_raw: np.ndarray,
    y: np.ndarray,
    groups: np.ndarray | list[Any],
    kinds: tuple[CalibrationKind, ...] = KINDS,
    max_folds: int = 5,
) -> CalibrationChoice:
    """Pick the calibration map by cross-fitted reliability on validation data, then refit it on all.

    Folds are whole trajectories (leave-trajectories-out, up to ``max_folds`` folds): a map judged
    on states of the trajectories it was fitted on would look better than it is. Every candidate
    is scored by the ECE of its out-of-fold predictions (Brier breaks ties); identity wins ties, as
    the map that assumes least.
    """
    p = np.asarray(p_raw, dtype=np.float64)
    t = np.asarray(y, dtype=bool)
    g = np.asarray(groups)
    if p.shape != t.shape or g.shape != t.shape or p.ndim != 1:
        raise InputError("scores, labels and groups must be equal-length 1-D arrays")
    if p.size == 0:
        raise InputError("choosing a calibration map needs labeled validation states")
    _, codes = np.unique(g, return_inverse=True)
    n_groups = int(codes.max()) + 1
    n_folds = min(max_folds, n_groups)
    fold = codes % n_folds
    scores: dict[str, dict[str, float]] = {}
    oofs: dict[str, np.ndarray] = {}
    for kind in kinds:
        oof = np.empty_like(p)
        for f in range(n_folds):
            held = fold == f
            if n_folds == 1:  # one trajectory: nothing to hold out, score in-sample (said in the dict)
                held = np.ones_like(held)
            fitted = fit_map(kind, p[~held] if n_folds > 1 else p, t[~held] if n_folds > 1 else t)
            oof[held] = fitted.apply(p[held])
        scores[kind] = {"ece": ece(oof, t), "brier": brier(oof, t)}
        oofs[kind] = oof
    best = min(
        kinds, key=lambda k: (round(scores[k]["ece"], 6), round(scores[k]["brier"], 6), KINDS.index(k))
    )
    chosen = fit_map(best, p, t)
    note = "; ".join(f"{k}: ECE {s['ece']:.4f}, Brier {s['brier']:.4f}" for k, s in scores.items())
    chosen = replace(chosen, fitted_on=f"validation, {n_folds}-fold by trajectory: {note}")
    return CalibrationChoice(chosen, scores, n_folds, oofs[best])
