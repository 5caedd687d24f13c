"""The monitor's learned part as ONNX nodes: standardizer, member nets, mean, calibration map.

Arithmetic follows ``Monitor.predict`` step for step: the standardizer in float64, the nets in
float32 (as torch runs them; the members side by side in one block-diagonal net), each member's
sigmoid cast to float64, then the ensemble mean and the calibration map in float64. So the graph
and the monitor agree to float32 rounding of the nets, and a decision V̂ ≥ α taken inside the
graph is taken on the same float64 number.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from onnx import TensorProto

from prism_core.deploy.ops import GraphBuilder
from prism_core.learning.reliability import LOGIT_EPS, CalibrationMap

if TYPE_CHECKING:
    from prism_core.learning.monitor import Monitor


def monitor_head(g: GraphBuilder, mon: Monitor, features: str) -> str:
    """Nodes from float64 features (N, F) to the calibrated float64 V̂ (N, 1); returns its name."""
    from torch import nn

    z64 = g.div(
        g.sub(features, g.const(mon.standardizer.mean, np.float64, "std_mean")),
        g.const(mon.standardizer.scale, np.float64, "std_scale"),
    )
    z = g.op("Cast", z64, to=TensorProto.FLOAT, out="z")
    # the members side by side in one net: layer 0 stacked, later layers block-diagonal (a node
    # costs about a microsecond at batch 1, whatever its width)
    layers = [[layer for layer in net if isinstance(layer, nn.Linear)] for net in mon.nets]
    cur = z
    for i in range(len(layers[0])):
        ws = [member[i].weight.detach().numpy().astype(np.float32) for member in layers]
        bs = [member[i].bias.detach().numpy().astype(np.float32) for member in layers]
        w = np.concatenate(ws, axis=0) if i == 0 else _block_diagonal(ws)
        b = g.const(np.concatenate(bs), np.float32, f"b{i}")
        cur = g.op("Gemm", cur, g.const(w, np.float32, f"w{i}"), b, out=f"h{i}", transB=1)
        if i < len(layers[0]) - 1:
            cur = g.op("Tanh", cur, out=f"t{i}")
    members = g.op("Cast", g.op("Sigmoid", cur, out="v_members32"), to=TensorProto.DOUBLE, out="v_members")
    total = g.op("ReduceSum", members, g.ints([1]), keepdims=1)  # (N, 1), members added in order
    raw = g.op("Div", total, g.const(float(len(mon.nets))), out="v_raw")
    return calibration_nodes(g, mon.calibration, raw)


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    rows, cols = sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols), dtype=np.float32)
    r = c = 0
    for b in blocks:
        out[r : r + b.shape[0], c : c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


def calibration_nodes(g: GraphBuilder, cal: CalibrationMap, raw: str) -> str:
    """The calibration map in float64, in the same form as ``CalibrationMap.apply``."""
    if cal.is_identity:
        return raw
    if cal.kind == "temperature":
        q = g.op("Clip", raw, g.const(LOGIT_EPS), g.const(1.0 - LOGIT_EPS))
        logit = g.op("Log", g.div(q, g.sub(g.const(1.0), q)))
        zc = g.add(g.div(logit, g.const(cal.temperature)), g.const(cal.bias))
        return g.op("Sigmoid", zc, out="v_cal")
    x = np.asarray(cal.knots_x, dtype=np.float64)
    y = np.asarray(cal.knots_y, dtype=np.float64)
    dx = g.sub(raw, g.const(x[:-1]))  # (N, 1) - (K,) -> (N, K)
    ramp = g.op("Clip", g.div(dx, g.const(np.diff(x))), g.const(0.0), g.const(1.0))
    rise = g.op("MatMul", ramp, g.const(np.diff(y)[:, None]))
    return g.op("Add", rise, g.const(y[0]), out="v_cal")
