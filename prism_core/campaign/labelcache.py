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
from prism_core.campaign.run import Executor, label_many, nominals
from prism_core.campaign.work import LabelWork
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

    @property
    def workers(self) -> int:
        return int(getattr(self.inner, "workers", 1))

    def nominal(self, seed: int) -> Trajectory:
        path = self.cache.trajectory_path(TrajectoryKey.sim(seed))
        if path.is_file():
            return Trajectory.load(path)
        traj = self.inner.nominal(seed)
        traj.save(path)
        return traj

    def _uncached(self, seeds: Sequence[int]) -> list[int]:
        return [s for s in seeds if not self.cache.trajectory_path(TrajectoryKey.sim(s)).is_file()]

    def prefetch(self, seeds: Sequence[int]) -> None:
        """Start the runs of the seeds the cache lacks, where the inner executor can."""
        prefetch = getattr(self.inner, "prefetch", None)
        if prefetch is not None:
            prefetch(self._uncached(seeds))

    def nominal_many(self, seeds: Sequence[int]) -> Iterator[tuple[int, Trajectory]]:
        """Cached runs first, then the missing ones, in parallel where the inner executor can."""
        missing = set(self._uncached(seeds))
        for seed in seeds:
            if seed not in missing:
                yield seed, Trajectory.load(self.cache.trajectory_path(TrajectoryKey.sim(seed)))
        for seed, traj in nominals(self.inner, [s for s in seeds if s in missing]):
            traj.save(self.cache.trajectory_path(TrajectoryKey.sim(seed)))
            yield seed, traj

    def _lookup(self, work: LabelWork) -> tuple[dict[TrajectoryKey, str], dict[LabelKey, Label]]:
        contents = {k: content_digest(t) for k, t in work.trajectories.items()}
        have: dict[LabelKey, Label] = {}
        for key, positions in work.by_trajectory().items():
            have |= self.cache.get_labels(contents[key], [work.requests[i] for i in positions])
        return contents, have

    def _keep(self, contents: dict[TrajectoryKey, str], todo: LabelWork, fresh: list[Label]) -> None:
        for key, positions in todo.by_trajectory().items():
            self.cache.put_labels(contents[key], [(todo.requests[i], fresh[i]) for i in positions])
        self.computed_labels += len(todo)

    def label(self, work: LabelWork) -> list[Label]:
        [(_, labels)] = list(self.label_many([work]))
        return labels

    def label_many(self, works: Sequence[LabelWork]) -> Iterator[tuple[LabelWork, list[Label]]]:
        """Each work's cached labels, the rest labeled through the inner executor in one batch per
        work (side by side where it can), each work given back once all its labels are known."""
        pending: dict[int, tuple[LabelWork, dict[TrajectoryKey, str], dict[LabelKey, Label]]] = {}
        todo: list[LabelWork] = []
        owner: dict[int, int] = {}
        for i, work in enumerate(works):
            contents, have = self._lookup(work)
            missing = [p for p, r in enumerate(work.requests) if r not in have]
            if not missing:
                yield work, [have[r] for r in work.requests]
                continue
            pending[i] = (work, contents, have)
            part = work.subset(missing)
            owner[id(part)] = i
            todo.append(part)
        for part, fresh in label_many(self.inner, todo):
            i = owner[id(part)]
            work, contents, have = pending.pop(i)
            self._keep(contents, part, fresh)
            have.update(zip(part.requests, fresh, strict=True))
            yield work, [have[r] for r in work.requests]
