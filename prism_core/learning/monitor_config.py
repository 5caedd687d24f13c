"""Hyper-parameters of monitor training, kept apart from the torch code that uses them: a campaign
config validates them without importing torch (labeling workers never load it)."""

from __future__ import annotations

from dataclasses import dataclass

from prism_core.errors import InputError


@dataclass(frozen=True)
class MonitorConfig:
    """Hyper-parameters of monitor training; defaults train a few thousand samples in seconds."""

    hidden: tuple[int, ...] = (64, 64)
    lr: float = 3e-3
    weight_decay: float = 1e-4
    batch_size: int = 256
    max_epochs: int = 200
    patience: int = 20
    holdout: float = 0.2
    members: int = 1
    seed: int = 0
    #: ε: targets become y (1 − ε) + ε / 2, so the loss no longer rewards outputs beyond
    #: [ε/2, 1 − ε/2]; 0 trains on the hard labels (and is bit-identical to no smoothing)
    label_smoothing: float = 0.0

    def __post_init__(self) -> None:
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise InputError(f"monitor hidden sizes must be positive, got {self.hidden}")
        if not 0.0 < self.holdout < 0.9:
            raise InputError(f"monitor holdout fraction must be in (0, 0.9), got {self.holdout}")
        if not 0.0 <= self.label_smoothing < 1.0:
            raise InputError(f"monitor label_smoothing must be in [0, 1), got {self.label_smoothing}")
        if self.members < 1:
            raise InputError(f"monitor members must be >= 1, got {self.members}")
        for name in ("lr", "batch_size", "max_epochs", "patience"):
            if getattr(self, name) <= 0:
                raise InputError(f"monitor {name} must be positive, got {getattr(self, name)}")
