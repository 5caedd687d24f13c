"""An on-disk cache of nominal trajectories and labels, so experiments never relabel a state.

Labels live in one SQLite file keyed by everything a label is a pure function of: the scenario
and its version, the physics engine's version (a MuJoCo release changes contacts), the DR ranges
(the dr seed is derived from the campaign seed, so a changed range with the same seed would
collide: ``dr_tag``), the *content* of the trajectory (a sha256 of its state rows, so a nominal
run that changed without a version bump can never be served another run's labels), the state
index and the dr seed. Nominal trajectories are ``.npz`` files next to it, per engine version.
The embedded campaign runner persists in the SQL store instead; this is only for experiments and
benchmarks.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from prism_core.campaign.keys import LabelKey
from prism_core.campaign.run import Executor, nominals
from prism_core.engine.labels import Label
from prism_core.engine.randomization import DRRanges
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.provenance import physics_tag

_SCHEMA = """
CREATE TABLE IF NOT EXISTS labels (
  scenario TEXT NOT NULL, version TEXT NOT NULL, engine TEXT NOT NULL, dr_tag TEXT NOT NULL,
  content TEXT NOT NULL, state_index INTEGER NOT NULL, dr_seed INTEGER NOT NULL, label TEXT NOT NULL,
  PRIMARY KEY (scenario, version, engine, dr_tag, content, state_index, dr_seed)
)
"""


CACHE_FILE = "labels-v2.sqlite"  # v1 keyed trajectories by their seed alone


def dr_tag(ranges: DRRanges) -> str:
    return json.dumps(ranges.to_dict(), sort_keys=True)


def content_digest(traj: Trajectory) -> str:
    """sha256 of the rows a label starts from (physics and controller state)."""
    h = hashlib.sha256()
    for arr in (traj.physics, traj.controller):
        a = np.ascontiguousarray(arr, dtype="<f8")
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


class LabelCache:
    def __init__(self, root: str | Path, scenario: str, version: str, ranges: DRRanges) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.scenario, self.version, self.tag = scenario, version, dr_tag(ranges)
        self.engine = physics_tag()
        self._db = sqlite3.connect(self.root / CACHE_FILE)
        self._db.execute(_SCHEMA)
        self._db.commit()

    def close(self) -> None:
        self._db.close()

    def trajectory_path(self, key: TrajectoryKey) -> Path:
        # nominal runs depend on the engine too: one folder per scenario version and engine
        return self.root / f"{self.scenario}-v{self.version}-{self.engine}" / f"{key}.npz"

    def get_labels(self, content: str, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        """Cached labels of ``keys``, all on the trajectory whose ``content_digest`` is ``content``."""
        rows = self._db.execute(
            "SELECT state_index, dr_seed, label FROM labels WHERE scenario=? AND version=? AND engine=? "
            "AND dr_tag=? AND content=?",
            (self.scenario, self.version, self.engine, self.tag, content),
        ).fetchall()
        have = {(int(i), int(s)): lab for i, s, lab in rows}
        out: dict[LabelKey, Label] = {}
        for k in keys:
            got = have.get((k.state_index, k.dr_seed))
            if got is not None:
                out[k] = Label.from_dict(json.loads(got))
        return out

    def put_labels(self, content: str, items: Sequence[tuple[LabelKey, Label]]) -> None:
        self._db.executemany(
            "INSERT OR REPLACE INTO labels VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    self.scenario,
                    self.version,
                    self.engine,
                    self.tag,
                    content,
                    k.state_index,
                    k.dr_seed,
                    json.dumps(lab.to_dict()),
                )
                for k, lab in items
            ],
        )
        self._db.commit()


class CachedExecutor:
    """Wraps an executor: trajectories and labels come from the cache when present."""

    def __init__(self, inner: Executor, cache: LabelCache) -> None:
        self.inner = inner
        self.cache = cache
        self.computed_labels = 0

    def nominal(self, seed: int) -> Trajectory:
        path = self.cache.trajectory_path(TrajectoryKey.sim(seed))
        if path.is_file():
            return Trajectory.load(path)
        traj = self.inner.nominal(seed)
        traj.save(path)
        return traj

    def nominal_many(self, seeds: Sequence[int]) -> Iterator[tuple[int, Trajectory]]:
        """Cached runs first, then the missing ones, in parallel where the inner executor can."""
        missing = []
        for seed in seeds:
            path = self.cache.trajectory_path(TrajectoryKey.sim(seed))
            if path.is_file():
                yield seed, Trajectory.load(path)
            else:
                missing.append(seed)
        for seed, traj in nominals(self.inner, missing):
            traj.save(self.cache.trajectory_path(TrajectoryKey.sim(seed)))
            yield seed, traj

    def label(self, trajectory: Trajectory, key: TrajectoryKey, requests: Sequence[LabelKey]) -> list[Label]:
        content = content_digest(trajectory)
        have = self.cache.get_labels(content, requests)
        todo = [r for r in requests if r not in have]
        if todo:
            fresh = self.inner.label(trajectory, key, todo)
            self.cache.put_labels(content, list(zip(todo, fresh, strict=True)))
            self.computed_labels += len(todo)
            have.update(zip(todo, fresh, strict=True))
        return [have[r] for r in requests]
