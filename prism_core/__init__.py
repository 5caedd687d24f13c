"""PRISM core: stoppability labeling, monitor learning and importance-sampled refinement.

Pure domain code on numpy, mujoco, torch and onnxruntime; it imports nothing from `services`.
"""

__version__ = "0.1.0"
