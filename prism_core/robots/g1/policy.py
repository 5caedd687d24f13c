"""The pretrained G1 velocity policy: batched onnxruntime inference and its observation.

The exported graph fixes the batch dimension at 1; it is a plain MLP (normaliser, Gemm/Elu), so the
loader rewrites the input/output batch dimension to a symbolic one in memory and one call serves a
whole batch of rollouts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort

from prism_core.errors import AssetError
from prism_core.robots.g1 import constants as C


def _batched_model_bytes(path: Path) -> bytes:
    try:
        model = onnx.load(str(path))  # reads policy.onnx.data beside it
    except Exception as exc:  # onnx raises several unrelated types for a bad or partial file
        raise AssetError(f"cannot load the G1 policy {path}: {exc}") from None
    for value in (*model.graph.input, *model.graph.output):
        dim0 = value.type.tensor_type.shape.dim[0]
        dim0.ClearField("dim_value")
        dim0.dim_param = "batch"
    del model.graph.value_info[:]  # intermediate shapes recorded with batch 1
    serialized: bytes = model.SerializeToString()
    return serialized


class VelocityPolicy:
    """obs (B, 96) float -> raw actions (B, 29) float64."""

    def __init__(self, onnx_path: Path | None = None) -> None:
        if onnx_path is None:
            from prism_core.assets import g1_asset_dir

            onnx_path = g1_asset_dir() / "policy" / "policy.onnx"
        opts = ort.SessionOptions()
        # batched calls are tiny; threads would only fight the physics threads for the cores
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self.session = ort.InferenceSession(
            _batched_model_bytes(Path(onnx_path)), opts, providers=["CPUExecutionProvider"]
        )
        self.input_name = self.session.get_inputs()[0].name
        self.output_name = self.session.get_outputs()[0].name

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(obs, dtype=np.float32)
        actions: np.ndarray = self.session.run([self.output_name], {self.input_name: x})[0].astype(np.float64)
        return actions


def quat_rotate_inverse(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate world vectors v (B, 3) into the frames of unit quaternions quat (B, 4) (w, x, y, z)."""
    w = quat[:, :1]
    u = quat[:, 1:4]
    along = np.sum(u * v, axis=1, keepdims=True)
    rotated: np.ndarray = v * (2 * w**2 - 1) - 2 * w * _cross(u, v) + 2 * u * along
    return rotated


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of (B, 3) arrays, as np.cross computes it (np.cross costs ~20 µs on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def projected_gravity(quat: np.ndarray) -> np.ndarray:
    """The world's down (0, 0, -1) in the frames of unit quaternions quat (B, 4): what
    ``quat_rotate_inverse(quat, down)`` gives, with the zero terms left out (a per-period cost)."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    out = np.empty((quat.shape[0], 3))
    out[:, 0] = 2 * (w * y - x * z)
    out[:, 1] = -2 * (w * x + y * z)
    out[:, 2] = 1 - 2 * (w * w + z * z)
    return out


def observation(
    base_quat: np.ndarray,
    base_angvel_local: np.ndarray,
    command: np.ndarray,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    last_action: np.ndarray,
) -> np.ndarray:
    """The 96-d observation for a batch: all (B, k) arrays, joints in policy order.

    ``base_angvel_local`` is the free joint's angular velocity, which MuJoCo already expresses in
    the pelvis frame.
    """
    b = base_quat.shape[0]
    grav = projected_gravity(base_quat)
    return np.concatenate(
        [
            base_angvel_local,
            grav,
            np.broadcast_to(command, (b, 3)),
            joint_pos - C.DEFAULT_POSE,
            joint_vel,
            last_action,
        ],
        axis=1,
    )


def action_to_target(action: np.ndarray) -> np.ndarray:
    target: np.ndarray = C.DEFAULT_POSE + C.ACTION_SCALE * action
    return target
