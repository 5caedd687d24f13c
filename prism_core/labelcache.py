"""An on-disk cache of nominal trajectories and labels, so experiments never relabel a state.

Labels live in one SQLite file keyed by (scenario, scenario version, trajectory key, state index,
dr seed) — everything a label is a pure function of, given the DR ranges hashed into the key of
the draw (the dr seed is derived from the campaign seed, so a changed range with the same seed
would collide: ``dr_tag`` keeps the ranges in the key too). Nominal trajectories are ``.npz``
files next to it. The embedded campaign runner persists in the SQL store instead; this is only
for experiments and benchmarks.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Sequence
from pathlib import Path

from prism_core.campaign import LabelKey
from prism_core.campaign_run import Executor
from prism_core.labels import Label
from prism_core.randomization import DRRanges
from prism_core.trajectory import Trajectory

_SCHEMA = """
CREATE TABLE IF NOT EXISTS labels (
  scenario TEXT NOT NULL, version TEXT NOT NULL, dr_tag TEXT NOT NULL, trajectory TEXT NOT NULL,
  state_index INTEGER NOT NULL, dr_seed INTEGER NOT NULL, label TEXT NOT NULL,
  PRIMARY KEY (scenario, version, dr_tag, trajectory, state_index, dr_seed)
)
"""


def dr_tag(ranges: DRRanges) -> str:
    return json.dumps(ranges.to_dict(), sort_keys=True)


class LabelCache:
    def __init__(self, root: str | Path, scenario: str, version: str, ranges: DRRanges) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.scenario, self.version, self.tag = scenario, version, dr_tag(ranges)
        self._db = sqlite3.connect(self.root / "labels.sqlite")
        self._db.execute(_SCHEMA)
        self._db.commit()

    def close(self) -> None:
        self._db.close()

    def trajectory_path(self, key: str) -> Path:
        return self.root / f"{self.scenario}-v{self.version}" / f"{key}.npz"

    def get_labels(self, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        out: dict[LabelKey, Label] = {}
        by_traj: dict[str, list[LabelKey]] = {}
        for k in keys:
            by_traj.setdefault(k.trajectory, []).append(k)
        for traj, ks in by_traj.items():
            rows = self._db.execute(
                "SELECT state_index, dr_seed, label FROM labels WHERE scenario=? AND version=? AND dr_tag=? "
                "AND trajectory=?",
                (self.scenario, self.version, self.tag, traj),
            ).fetchall()
            have = {(int(i), int(s)): lab for i, s, lab in rows}
            for k in ks:
                got = have.get((k.state_index, k.dr_seed))
                if got is not None:
                    out[k] = Label.from_dict(json.loads(got))
        return out

    def put_labels(self, items: Sequence[tuple[LabelKey, Label]]) -> None:
        self._db.executemany(
            "INSERT OR REPLACE INTO labels VALUES (?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    self.scenario,
                    self.version,
                    self.tag,
                    k.trajectory,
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
        path = self.cache.trajectory_path(f"sim-{seed}")
        if path.is_file():
            return Trajectory.load(path)
        traj = self.inner.nominal(seed)
        traj.save(path)
        return traj

    def label(self, trajectory: Trajectory, key: str, requests: Sequence[LabelKey]) -> list[Label]:
        have = self.cache.get_labels(requests)
        todo = [r for r in requests if r not in have]
        if todo:
            fresh = self.inner.label(trajectory, key, todo)
            self.cache.put_labels(list(zip(todo, fresh, strict=True)))
            self.computed_labels += len(todo)
            have.update(zip(todo, fresh, strict=True))
        return [have[r] for r in requests]
