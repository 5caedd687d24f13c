"""V̂ of trigger states from a monitor's ONNX graph (onnxruntime only: no torch on the worker path)."""

from __future__ import annotations

import numpy as np


def onnx_v_hat(onnx: bytes, features: np.ndarray) -> np.ndarray:
    """The monitor's P(safe) of each row of ``features`` (N, F)."""
    import onnxruntime as ort

    sess = ort.InferenceSession(onnx, providers=["CPUExecutionProvider"])
    x = np.ascontiguousarray(features, dtype=np.float32)
    return np.asarray(sess.run(None, {"features": x})[0], dtype=np.float64).reshape(len(x), -1)[:, 0]
