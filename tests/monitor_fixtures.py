"""Monitors trained in the tests: block_brake on its closed-form labels (seconds to train)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from prism_core.learning.monitor import Monitor, MonitorConfig, train_monitor
from prism_core.scenarios import get_scenario


def block_brake_monitor(seeds: Iterable[int], max_epochs: int, alpha: float = 0.5) -> Monitor:
    """A block_brake monitor on every state of the nominal ``seeds``, labeled by the boundary."""
    s = get_scenario("block_brake")
    trajs = [s.nominal(seed) for seed in seeds]
    x = np.concatenate([s.features(t.physics, t.controller) for t in trajs])
    y = np.concatenate([s.true_stoppable(t.physics) for t in trajs])
    return train_monitor(
        x, y, feature_names=s.feature_names(), scenario=s.name, scenario_version=s.version,
        config=MonitorConfig(max_epochs=max_epochs), alpha=alpha,
    )  # fmt: skip
