"""The campaign planner: a pure state machine, "given what is stored so far, what comes next".

The planner holds no campaign state of its own. Each call to ``CampaignPlanner.next_action``
reads the store and returns one ``Action`` (``prism_core.campaign.actions``):

- ``NeedTrajectories(seeds)``  — simulate these nominal seeds and store them (keys ``sim-<seed>``);
- ``NeedLabels(requests)``     — label these (trajectory key, state index, dr_seed) and store them;
- ``Train(iteration, selection, stats)`` — train monitor ``iteration`` on the labels in
  ``selection``, evaluate it, store the monitor and its ``IterationResult`` row
  (``prism_core.campaign.run.execute_train`` does exactly that);
- ``Done(rows)``.

So a runner may be killed at any moment and restarted: the next call finds what is already
stored and asks only for what is missing. Requests are a function of the config and of stored,
immutable data (trajectories, labels, monitors, which are deterministic in their seeds), so a
rerun asks for the very same requests. An iteration counts as done once its row is stored.

Trajectory roles, in source order (uploaded keys first, then simulated seeds): the first ``n_val``
are the fixed validation set, the next ``n_test`` the held-out test set, the rest the training
stream: ``n0`` for iteration 0, then ``n_i`` per refinement iteration 1..``iterations``.
Validation, test and the ``n0`` initial trajectories are labeled uniformly (``val_stride``,
``test_stride``, ``init_stride``); refinement trajectories follow ``prism_core.learning.sampling``.
Each chosen state is labeled ``repeats`` times, each with its own DR seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from prism_core.campaign.actions import Action, Done, NeedLabels, NeedTrajectories, Train
from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.keys import LabelKey, dr_seed_for
from prism_core.campaign.results import IterationResult
from prism_core.campaign.store import CampaignStore
from prism_core.engine.labels import Label, Reason
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.errors import InputError
from prism_core.learning.losses import bce
from prism_core.learning.sampling import (
    conformal_quantile,
    label_free_scores,
    loss_triggers,
    uniform_indices,
    window_candidates,
)

if TYPE_CHECKING:  # the scenario registry imports MuJoCo; the planner only calls a scenario it is given
    from prism_core.scenarios.base import Scenario


@dataclass(frozen=True)
class Refinement:
    """Refinement iteration k's new label requests and their counts (``stats``), unless the
    coarse labels they are chosen from are not stored yet: then ``blocked_on`` asks for them."""

    requests: list[LabelKey]
    stats: dict[str, Any]
    blocked_on: NeedLabels | None = None


class CampaignPlanner:
    """Decides the next action from the config, the scenario's features and the store.

    It caches features and monitor scores of immutable stored data only; a fresh planner on the
    same store decides exactly the same.
    """

    def __init__(self, config: CampaignConfig, scenario: Scenario) -> None:
        self.cfg = config
        self.scenario = scenario
        self._features: dict[TrajectoryKey, np.ndarray] = {}

    # -- helpers ------------------------------------------------------------------------------

    def requests(self, key: TrajectoryKey, indices: Sequence[int] | np.ndarray) -> list[LabelKey]:
        return [
            LabelKey(key, int(i), dr_seed_for(self.cfg.seed, key, int(i), r))
            for i in indices
            for r in range(self.cfg.repeats)
        ]

    def features(self, store: CampaignStore, key: TrajectoryKey) -> np.ndarray:
        if key not in self._features:
            traj = _require_trajectory(store, key)
            self._features[key] = np.asarray(self.scenario.features(traj.physics, traj.controller))
        return self._features[key]

    def uniform(self, store: CampaignStore, keys: Sequence[TrajectoryKey], stride: int) -> list[LabelKey]:
        out: list[LabelKey] = []
        for k in keys:
            out += self.requests(k, uniform_indices(len(_require_trajectory(store, k)), stride))
        return out

    def base_requests(self, store: CampaignStore) -> tuple[list[LabelKey], list[LabelKey], list[LabelKey]]:
        roles = self.cfg.roles()
        return (
            self.uniform(store, roles.val, self.cfg.val_stride),
            self.uniform(store, roles.test, self.cfg.test_stride),
            self.uniform(store, self.cfg.new_keys(0), self.cfg.init_stride),
        )

    def excluded(self, label: Label) -> bool:
        """Whether a label is left out of training and metrics (the task's own contacts, by default)."""
        return self.cfg.exclude_nominal_contact and label.reason is Reason.NOMINAL_CONTACT

    def xy(
        self, store: CampaignStore, keys: Sequence[LabelKey], *, keep_excluded: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Features and labels (True = safe) of stored labels, in the order of keys.

        Labels the config excludes (``excluded``) are dropped, unless ``keep_excluded``; every
        trainer, metric and experiment reads labels through here, so both runtimes drop the same.
        """
        x, y, _ = self.xyg(store, keys, keep_excluded=keep_excluded)
        return x, y

    def xyg(
        self, store: CampaignStore, keys: Sequence[LabelKey], *, keep_excluded: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``xy`` plus each kept label's trajectory key (the cluster of trajectory-level intervals)."""
        labels = store.get_labels(keys)
        missing = [k for k in keys if k not in labels]
        if missing:
            raise InputError(f"{len(missing)} labels are not stored yet, e.g. {missing[0]}")
        if not keep_excluded:
            keys = [k for k in keys if not self.excluded(labels[k])]
        if not keys:
            empty = np.zeros(0, dtype=object)
            return np.zeros((0, len(self.scenario.feature_names()))), np.zeros(0, dtype=bool), empty
        x = np.stack([self.features(store, k.trajectory)[k.state_index] for k in keys])
        y = np.array([labels[k].safe for k in keys], dtype=bool)
        g = np.array([k.trajectory for k in keys], dtype=object)
        return x, y, g

    # -- iteration k's new requests -----------------------------------------------------------

    def refinement(self, store: CampaignStore, k: int) -> Refinement:
        """Requests of refinement iteration k >= 1, or (``blocked_on``) the labels needed before
        they are known."""
        cfg = self.cfg
        monitor = store.get_monitor(k - 1)
        if monitor is None:
            raise InputError(f"campaign store has iteration {k - 1}'s row but not its monitor")
        rule = cfg.rule()
        chosen: list[LabelKey] = []
        stats: dict[str, Any] = {"n_coarse": 0, "n_fine": 0, "n_triggers": 0}
        coarse_all: list[LabelKey] = []
        per_traj: list[tuple[TrajectoryKey, np.ndarray]] = []
        for key in cfg.new_keys(k):
            n = len(_require_trajectory(store, key))
            coarse = uniform_indices(n, cfg.coarse_stride)
            per_traj.append((key, coarse))
            coarse_all += self.requests(key, coarse)
        if cfg.acquisition == "loss":
            missing = _missing(store, coarse_all)
            if missing:
                return Refinement([], stats, blocked_on=NeedLabels(missing, f"iteration {k}: coarse"))
            x_val, y_val = self.xy(store, self.base_requests(store)[0])
            q = conformal_quantile(bce(monitor.predict(x_val), y_val), cfg.delta)
            for key, coarse in per_traj:
                reqs = self.requests(key, coarse)
                x, y = self.xy(store, reqs, keep_excluded=True)
                stored = store.get_labels(reqs)
                # an excluded label says nothing about the monitor: it never triggers a window
                counts = np.array([not self.excluded(stored[r]) for r in reqs], dtype=float)
                loss = bce(monitor.predict(x), y) * counts
                loss = loss.reshape(len(coarse), cfg.repeats).mean(axis=1)
                trig, score = loss_triggers(coarse, loss, q)
                fine = window_candidates(len(self.features(store, key)), trig, score, rule, coarse)
                chosen += reqs + self.requests(key, fine)
                stats["n_coarse"] += len(coarse)
                stats["n_fine"] += len(fine)
                stats["n_triggers"] += len(trig)
        else:
            qs = []
            for key, coarse in per_traj:
                feats = self.features(store, key)
                grid = uniform_indices(len(feats), cfg.fine_stride)
                score = label_free_scores(
                    monitor.predict(feats[grid]),
                    monitor.disagreement(feats[grid]),
                    cfg.acquisition,
                    cfg.alpha,
                )
                q = conformal_quantile(score, cfg.delta)
                qs.append(q)
                hit = score >= q
                fine = window_candidates(len(feats), grid[hit], score[hit], rule, coarse)
                chosen += self.requests(key, coarse) + self.requests(key, fine)
                stats["n_coarse"] += len(coarse)
                stats["n_fine"] += len(fine)
                stats["n_triggers"] += int(hit.sum())
            q = float(np.mean(qs)) if qs else math.nan
        stats["threshold"] = float(q)
        return Refinement(chosen, stats)

    # -- the state machine --------------------------------------------------------------------

    def next_action(self, store: CampaignStore) -> Action:
        cfg = self.cfg
        roles = cfg.roles()
        need = self._missing_trajectories(store, roles.val + roles.test + cfg.new_keys(0))
        if need is not None:
            return need
        val_req, test_req, init_req = self.base_requests(store)
        missing = _missing(store, val_req + test_req + init_req)
        if missing:
            return NeedLabels(missing, "initial: validation, test and iteration 0")
        selection = list(init_req)
        rows: list[IterationResult] = []
        for k in range(cfg.iterations + 1):
            if k > 0:
                need = self._missing_trajectories(store, cfg.new_keys(k))
                if need is not None:
                    return need
                got = self.refinement(store, k)
                if got.blocked_on is not None:
                    return got.blocked_on
                new, stats = got.requests, got.stats
                missing = _missing(store, new)
                if missing:
                    return NeedLabels(missing, f"iteration {k}: fine windows")
                selection = selection + new
            else:
                stats = {"n_coarse": 0, "n_fine": 0, "n_triggers": 0, "threshold": None}
            row = store.get_iteration(k)
            if row is None:
                return Train(k, list(selection), {**stats, "n_new_labels": len(new) if k else len(selection)})
            rows.append(row)
        return Done(rows)

    def _missing_trajectories(
        self, store: CampaignStore, keys: Sequence[TrajectoryKey]
    ) -> NeedTrajectories | None:
        absent = [k for k in keys if store.get_trajectory(k) is None]
        if not absent:
            return None
        uploaded = [k for k in absent if not k.is_sim]
        if uploaded:
            raise InputError(f"uploaded trajectory '{uploaded[0]}' is not in the campaign store")
        return NeedTrajectories([k.seed for k in absent])


def _require_trajectory(store: CampaignStore, key: TrajectoryKey) -> Trajectory:
    traj = store.get_trajectory(key)
    if traj is None:
        raise InputError(f"trajectory '{key}' is not in the campaign store")
    return traj


def _missing(store: CampaignStore, keys: Sequence[LabelKey]) -> list[LabelKey]:
    have = store.get_labels(keys)
    seen: set[LabelKey] = set()
    out = []
    for k in keys:
        if k not in have and k not in seen:
            seen.add(k)
            out.append(k)
    return out
