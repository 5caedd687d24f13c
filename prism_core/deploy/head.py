"""The monitor's learned part as ONNX nodes: standardizer, member nets, mean, calibration map.

Arithmetic follows ``Monitor.predict`` step for step: the standardizer in float64, the nets in
float32 (as torch runs them), each member's sigmoid cast to float64, then the ensemble mean and
the calibration map in float64. So the graph and the monitor agree to float32 rounding of the
nets, and a decision V̂ ≥ α taken inside the graph is taken on the same float64 number.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from onnx import TensorProto

from prism_core.deploy.ops import GraphBuilder
from prism_core.reliability import LOGIT_EPS, CalibrationMap

if TYPE_CHECKING:
    from prism_core.monitor import Monitor


def monitor_head(g: GraphBuilder, mon: Monitor, features: str) -> str:
    """Nodes from float64 features (N, F) to the calibrated float64 V̂ (N, 1); returns its name."""
    from torch import nn

    z64 = g.div(
        g.sub(features, g.const(mon.standardizer.mean, np.float64, "std_mean")),
        g.const(mon.standardizer.scale, np.float64, "std_scale"),
    )
    z = g.op("Cast", z64, to=TensorProto.FLOAT, out="z")
    members = []
    for m, net in enumerate(mon.nets):
        cur = z
        linears = [layer for layer in net if isinstance(layer, nn.Linear)]
        for i, lin in enumerate(linears):
            w = g.const(lin.weight.detach().numpy(), np.float32, f"m{m}_w{i}")
            b = g.const(lin.bias.detach().numpy(), np.float32, f"m{m}_b{i}")
            cur = g.op("Gemm", cur, w, b, out=f"m{m}_h{i}", transB=1)
            if i < len(linears) - 1:
                cur = g.op("Tanh", cur, out=f"m{m}_t{i}")
        v = g.op("Sigmoid", cur, out=f"m{m}_v")
        members.append(g.op("Cast", v, to=TensorProto.DOUBLE, out=f"m{m}_v64"))
    total = members[0]
    for v in members[1:]:  # onnxruntime's Mean is float32 only; numpy's mean adds in this order
        total = g.add(total, v)
    raw = g.op("Div", total, g.const(float(len(members))), out="v_raw")
    return calibration_nodes(g, mon.calibration, raw)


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
