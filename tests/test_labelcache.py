"""The label cache serves a label only for the very state rows (and engine) that produced it."""

from __future__ import annotations

import numpy as np

from prism_core.campaign.keys import LabelKey
from prism_core.campaign.labelcache import CachedExecutor, LabelCache, content_digest
from prism_core.campaign.work import LabelWork
from prism_core.engine.randomization import DRRanges
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.scenarios import get_scenario


class _Counting:
    """An executor that labels for real (block_brake) and counts what it was asked."""

    def __init__(self) -> None:
        from prism_core.campaign.config import CampaignConfig
        from prism_core.campaign.run import LocalExecutor

        self.inner = LocalExecutor(get_scenario("block_brake"), CampaignConfig(scenario="block_brake"), 1)
        self.asked = 0

    def nominal(self, seed):
        return self.inner.nominal(seed)

    def label(self, work):
        self.asked += len(work)
        return self.inner.label(work)


def test_a_changed_trajectory_under_the_same_key_is_relabeled(tmp_path):
    sc = get_scenario("block_brake")
    traj = sc.nominal(4)
    changed = sc.nominal(4)
    changed.physics = changed.physics.copy()
    changed.physics[:, sc._v] *= 1.5  # same key "sim-4", other motion (as after a nominal-code change)
    assert content_digest(traj) != content_digest(changed)
    inner = _Counting()
    cached = CachedExecutor(inner, LabelCache(tmp_path, sc.name, sc.version, DRRanges()))
    reqs = [LabelKey(TrajectoryKey.sim(4), i, 100 + i) for i in range(0, len(traj), 20)]
    key = TrajectoryKey.sim(4)
    first = cached.label(LabelWork.on(traj, key, reqs))
    assert inner.asked == len(reqs)
    assert cached.label(LabelWork.on(traj, key, reqs)) == first and inner.asked == len(reqs)  # from cache
    again = cached.label(LabelWork.on(changed, key, reqs))
    assert inner.asked == 2 * len(reqs)  # nothing served from the other trajectory's labels
    assert [a.to_dict() for a in again] != [f.to_dict() for f in first]


def test_labels_of_another_engine_version_are_not_served(tmp_path, monkeypatch):
    sc = get_scenario("block_brake")
    traj = sc.nominal(2)
    reqs = [LabelKey(TrajectoryKey.sim(2), i, i) for i in (0, 10)]
    cache = LabelCache(tmp_path, sc.name, sc.version, DRRanges())
    labels = _Counting().label(LabelWork.on(traj, TrajectoryKey.sim(2), reqs))
    cache.put_labels(content_digest(traj), list(zip(reqs, labels, strict=True)))
    assert len(cache.get_labels(content_digest(traj), reqs)) == 2
    monkeypatch.setattr("prism_core.campaign.labelcache.physics_tag", lambda: "mujoco-0.0.0")
    other = LabelCache(tmp_path, sc.name, sc.version, DRRanges())
    assert other.get_labels(content_digest(traj), reqs) == {}
    assert other.trajectory_path(TrajectoryKey.sim(2)) != cache.trajectory_path(TrajectoryKey.sim(2))
    assert np.array_equal(traj.physics, sc.nominal(2).physics)  # nominal runs themselves are deterministic
