"""An on-disk cache of trained monitors, so rerunning an experiment's analysis does not retrain.

Training is deterministic in its inputs, so a monitor is a pure function of the training arrays,
the hyper-parameters, the seed, α, the training code and torch's version; the key is a sha256 of
all of them (the code by the source of the modules that train). A hit loads the saved file, which
predicts exactly what the freshly trained monitor would. Only experiments use it; campaigns in the
services store their monitors themselves.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from prism_core.learning import losses, monitor, monitor_config
from prism_core.learning.monitor import Monitor, train_monitor
from prism_core.provenance import library_versions


def _code_digest() -> str:
    h = hashlib.sha256()
    for mod in (monitor, losses, monitor_config):
        assert mod.__file__ is not None  # modules loaded from source files always have one
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()


class MonitorCache:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._code = _code_digest() + str(library_versions()["torch"])  # torch is a hard dependency
        self.hits = 0

    def key(self, x: np.ndarray, y: np.ndarray, kw: dict[str, Any]) -> str:
        h = hashlib.sha256(self._code.encode())
        # labels as float64: shares of safe rollouts must not collapse to booleans; the arrays
        # among the keywords (rollout counts, design weights) are hashed by value, never by repr
        arrays = {k: v for k, v in kw.items() if isinstance(v, np.ndarray)}
        for a in (x, y, *(arrays[k] for k in sorted(arrays))):
            a = np.ascontiguousarray(a, dtype="<f8")
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        meta = {k: (asdict(v) if k == "config" else v) for k, v in kw.items() if k not in arrays}
        meta["arrays"] = sorted(arrays)
        h.update(json.dumps(meta, sort_keys=True, default=str).encode())
        return h.hexdigest()

    def train(self, x: np.ndarray, y: np.ndarray, **kw: Any) -> Monitor:
        """``train_monitor(x, y, **kw)``, or the monitor it trained before on the same inputs."""
        path = self.root / f"{self.key(x, y, kw)}.pt"
        if path.is_file():
            self.hits += 1
            return Monitor.load(path)
        mon = train_monitor(x, y, **kw)
        mon.save(path)
        return mon
