"""A small ONNX graph builder: named nodes and constants, and the few composite operations the
deployable monitor needs (atan2, floored modulo, rotation matrices of quaternions).

ONNX has no Atan2 and its Mod follows C's fmod; both are written out here so that the graph
computes exactly what numpy's ``arctan2`` and ``%`` do in the feature code (up to float rounding).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from onnx import NodeProto, TensorProto, helper, numpy_helper

if TYPE_CHECKING:
    import onnx

ONNX_OPSET = 17
IR_VERSION = 8
DTYPES = {np.dtype(np.float64): TensorProto.DOUBLE, np.dtype(np.float32): TensorProto.FLOAT}


class GraphBuilder:
    """Nodes and initializers of one graph; every intermediate gets a fresh, readable name."""

    def __init__(self, dtype: type = np.float64) -> None:
        self.dtype = np.dtype(dtype)
        self.nodes: list[NodeProto] = []
        self.inits: list[TensorProto] = []
        self._n = 0
        self._consts: dict[tuple[str, bytes, tuple[int, ...]], str] = {}

    def name(self, hint: str) -> str:
        self._n += 1
        return f"{hint}_{self._n}"

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs: Any) -> str:
        name = out or self.name(op_type.lower())
        self.nodes.append(helper.make_node(op_type, list(inputs), [name], **attrs))
        return name

    def ops(self, op_type: str, inputs: list[str], n_out: int, hint: str, **attrs: Any) -> list[str]:
        names = [self.name(hint) for _ in range(n_out)]
        self.nodes.append(helper.make_node(op_type, inputs, names, **attrs))
        return names

    def const(self, value: Any, dtype: Any = None, name: str | None = None) -> str:
        """An initializer (deduplicated by value when unnamed)."""
        arr = np.asarray(value, dtype=dtype or self.dtype)
        key = (str(arr.dtype), arr.tobytes(), arr.shape)
        if name is None and key in self._consts:
            return self._consts[key]
        nm = name or self.name("c")
        self.inits.append(numpy_helper.from_array(arr, nm))
        if name is None:
            self._consts[key] = nm
        return nm

    def ints(self, values: list[int]) -> str:
        return self.const(np.asarray(values, dtype=np.int64), dtype=np.int64)

    # -- shapes --------------------------------------------------------------------------------

    def cols(self, x: str, start: int, stop: int) -> str:
        """x[:, start:stop]."""
        return self.op("Slice", x, self.ints([start]), self.ints([stop]), self.ints([1]))

    def col(self, x: str, i: int) -> str:
        return self.cols(x, i, i + 1)

    def concat(self, parts: list[str]) -> str:
        return self.op("Concat", *parts, axis=1)

    # -- arithmetic ------------------------------------------------------------------------------

    def add(self, a: str, b: str) -> str:
        return self.op("Add", a, b)

    def sub(self, a: str, b: str) -> str:
        return self.op("Sub", a, b)

    def mul(self, a: str, b: str) -> str:
        return self.op("Mul", a, b)

    def div(self, a: str, b: str) -> str:
        return self.op("Div", a, b)

    def scale(self, a: str, k: float) -> str:
        return self.mul(a, self.const(k))

    def hypot(self, x: str, y: str) -> str:
        return self.op("Sqrt", self.add(self.mul(x, x), self.mul(y, y)))

    def where(self, cond: str, a: str, b: str) -> str:
        return self.op("Where", cond, a, b)

    def atan2(self, y: str, x: str) -> str:
        """numpy's arctan2, elementwise, in float64. onnxruntime's Atan is float32 only: it gives
        θ₀ = atan(t) of the octant-reduced t = min(|x|, |y|) / max(|x|, |y|) ∈ [0, 1] to ~1e-7, and
        one Newton step in float64, θ₀ + (t cos θ₀ − sin θ₀) / (cos θ₀ + t sin θ₀), leaves an error
        of order 1e-21; then θ is put in its octant."""
        zero, one = self.const(0.0), self.const(1.0)
        ax, ay = self.op("Abs", x), self.op("Abs", y)
        hi = self.op("Max", ax, ay)
        t = self.div(self.op("Min", ax, ay), self.where(self.op("Equal", hi, zero), one, hi))
        a0 = self.op("Cast", self.op("Atan", self.op("Cast", t, to=TensorProto.FLOAT)), to=TensorProto.DOUBLE)
        c, s = self.op("Cos", a0), self.op("Sin", a0)
        a = self.add(a0, self.div(self.sub(self.mul(t, c), s), self.add(c, self.mul(t, s))))
        a = self.where(self.op("Greater", ay, ax), self.sub(self.const(math.pi / 2), a), a)
        a = self.where(self.op("Less", x, zero), self.sub(self.const(math.pi), a), a)
        return self.where(self.op("Less", y, zero), self.op("Neg", a), a)

    def floor_mod(self, x: str, m: float) -> str:
        """Python's ``x % m`` for m > 0 (the sign of the divisor)."""
        k = self.op("Floor", self.div(x, self.const(m)))
        return self.sub(x, self.mul(k, self.const(m)))

    def wrap_angle(self, a: str) -> str:
        """(a + π) % 2π − π, as the feature code wraps relative yaws."""
        pi = self.const(math.pi)
        return self.sub(self.floor_mod(self.add(a, pi), 2 * math.pi), pi)


#: R(q) of a unit quaternion q = (w, x, y, z) as quadratic forms: R.flat[k] = Σ_ab A[4a + b, k] q_a q_b
ROTATION_FORMS = np.zeros((16, 9))
for _k, _terms in enumerate(
    [
        ((0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1)),  # R00 = ww + xx − yy − zz
        ((1, 2, 2), (0, 3, -2)),  # R01 = 2(xy − wz)
        ((1, 3, 2), (0, 2, 2)),  # R02 = 2(xz + wy)
        ((1, 2, 2), (0, 3, 2)),  # R10 = 2(xy + wz)
        ((0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1)),  # R11
        ((2, 3, 2), (0, 1, -2)),  # R12 = 2(yz − wx)
        ((1, 3, 2), (0, 2, -2)),  # R20 = 2(xz − wy)
        ((2, 3, 2), (0, 1, 2)),  # R21 = 2(yz + wx)
        ((0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)),  # R22
    ]
):
    for _a, _b, _c in _terms:
        ROTATION_FORMS[4 * _a + _b, _k] += _c


def rotation_entries(
    g: GraphBuilder, q: str, columns: list[int], batch_dims: int, negate: list[int] | None = None
) -> str:
    """Entries ``columns`` of R(q).flat for quaternions q (..., 4) (``negate``: positions in
    ``columns`` taken with a minus sign): the products q_a q_b, then one MatMul."""
    # q_a q_b as (…, 4, 1) * (…, 1, 4): onnxruntime's Einsum plans every call (~8 µs at batch 1)
    outer = g.mul(g.op("Unsqueeze", q, g.ints([-1])), g.op("Unsqueeze", q, g.ints([-2])))
    flat = g.op("Reshape", outer, g.ints([0, 16] if batch_dims == 1 else [0, 0, 16]))
    forms = ROTATION_FORMS[:, columns].copy()
    for i in negate or []:
        forms[:, i] = -forms[:, i]
    return g.op("MatMul", flat, g.const(forms))


def normalize_quat(g: GraphBuilder, q: str) -> str:
    """q / |q| for an (N, 4) block: a robot's estimator may hand over a quaternion a little off unit."""
    norm = g.op("Sqrt", g.op("ReduceSum", g.mul(q, q), g.ints([1]), keepdims=1))
    return g.div(q, norm)


def make_model(
    g: GraphBuilder,
    name: str,
    inputs: list[onnx.ValueInfoProto],
    outputs: list[onnx.ValueInfoProto],
    meta: dict[str, str],
) -> onnx.ModelProto:
    import onnx

    graph = helper.make_graph(g.nodes, name, inputs, outputs, g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)])
    model.ir_version = IR_VERSION
    for k, v in meta.items():
        model.metadata_props.add(key=k, value=v)
    onnx.checker.check_model(model)
    return model


def tensor(name: str, dtype: int, shape: list[Any]) -> onnx.ValueInfoProto:
    return helper.make_tensor_value_info(name, dtype, shape)
