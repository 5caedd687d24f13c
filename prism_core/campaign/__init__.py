"""A PRISM campaign as a pure state machine: "given what is stored so far, what comes next".

The planner holds no campaign state of its own. Each call to ``CampaignPlanner.next_action``
reads the store and returns one of

- ``NeedTrajectories(seeds)``  — simulate these nominal seeds and store them (keys ``sim-<seed>``);
- ``NeedLabels(requests)``     — label these (trajectory key, state index, dr_seed) and store them;
- ``Train(iteration, selection, stats)`` — train monitor ``iteration`` on the labels in
  ``selection``, evaluate it, store the monitor and its ``IterationResult`` row
  (``campaign_run.execute_train`` does exactly that);
- ``Done(rows)``.

So a runner may be killed at any moment and restarted: the next call finds what is already
stored and asks only for what is missing. Requests are a function of the config and of stored,
immutable data (trajectories, labels, monitors, which are deterministic in their seeds), so a
rerun asks for the very same requests. An iteration counts as done once its row is stored.

Trajectory roles, in source order (uploaded ids first, then simulated seeds): the first ``n_val``
are the fixed validation set, the next ``n_test`` the held-out test set, the rest the training
stream: ``n0`` for iteration 0, then ``n_i`` per refinement iteration 1..``iterations``.
Validation, test and the ``n0`` initial trajectories are labeled uniformly (``val_stride``,
``test_stride``, ``init_stride``); refinement trajectories follow ``prism_core.learning.sampling``.
Each chosen state is labeled ``repeats`` times, each with its own DR seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Annotated, Any, Literal, NamedTuple, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from prism_core.engine.labels import Label, Reason
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.engine.trajectory import Trajectory
from prism_core.errors import InputError
from prism_core.learning.losses import bce
from prism_core.learning.monitor_config import MonitorConfig
from prism_core.learning.sampling import (
    WindowRule,
    conformal_quantile,
    label_free_scores,
    loss_triggers,
    uniform_indices,
    window_candidates,
)

if TYPE_CHECKING:  # the monitor (torch) is only handled here, never built: workers import this module
    from prism_core.learning.monitor import Monitor

SIM_PREFIX = "sim-"


def sim_key(seed: int) -> str:
    return f"{SIM_PREFIX}{int(seed)}"


#: upper bounds of a campaign's size fields. They keep one request from asking for unbounded work
#: (a planner step walks every trajectory of every iteration); the total label count has its own
#: cap, set by whoever runs campaigns (``PRISM_MAX_CAMPAIGN_LABELS`` in the service).
MAX_TRAJECTORIES = 10_000
MAX_ITERATIONS = 200
MAX_STRIDE = 100_000
MAX_REPEATS = 64
MAX_SEED = 2**31 - 1  # campaign seeds feed torch and numpy seeds derived as seed * 1000 + k
MAX_SIM_SEED = 2**62  # trajectory seeds are stored in 64-bit columns
MAX_LAYERS = 8
MAX_WIDTH = 1024
MAX_EPOCHS = 10_000
MAX_MEMBERS = 16

Count = Annotated[int, Field(ge=1, le=MAX_TRAJECTORIES)]
Stride = Annotated[int, Field(ge=1, le=MAX_STRIDE)]
Width = Annotated[int, Field(ge=1, le=MAX_WIDTH)]
SimSeed = Annotated[int, Field(ge=0, le=MAX_SIM_SEED)]


class MonitorSettings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    hidden: tuple[Width, ...] = Field((64, 64), min_length=1, max_length=MAX_LAYERS)
    lr: float = Field(3e-3, gt=0, le=1)
    max_epochs: int = Field(200, ge=1, le=MAX_EPOCHS)
    patience: int = Field(20, ge=1, le=MAX_EPOCHS)
    members: int = Field(1, ge=1, le=MAX_MEMBERS)

    def config(self, seed: int) -> MonitorConfig:
        return MonitorConfig(
            hidden=self.hidden,
            lr=self.lr,
            max_epochs=self.max_epochs,
            patience=self.patience,
            members=self.members,
            seed=seed,
        )


class CampaignConfig(BaseModel):
    """Everything that determines a campaign; two equal configs ask for equal work.

    Defaults here are generic; a scenario's own (``Scenario.campaign_defaults``) come first, see
    ``scenario_config``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    scenario: str = Field(min_length=1, max_length=64)
    n0: Count = Field(3, description="initial trajectories (iteration 0)")
    n_i: Count = Field(3, description="new trajectories per refinement iteration")
    iterations: int = Field(17, ge=0, le=MAX_ITERATIONS, description="refinement iterations K; monitors 0..K")
    init_stride: Stride = Field(10, description="uniform stride of the n0 initial trajectories")
    coarse_stride: Stride = 20
    fine_stride: Stride = 2
    window: int = Field(20, ge=0, le=MAX_STRIDE, description="half-width of a fine window, in states")
    delta: float = Field(0.2, gt=0, lt=1, description="importance region: loss >= (1-δ) quantile")
    beta: float = Field(0.5, ge=0, lt=1, description="fraction of new labels spent on fine windows")
    alpha: float = Field(0.5, gt=0, lt=1, description="decision threshold V̂ >= α")
    acquisition: Literal["loss", "margin", "ensemble"] = "loss"
    n_val: Count = 3
    n_test: int = Field(3, ge=0, le=MAX_TRAJECTORIES)
    val_stride: Stride = 10
    test_stride: Stride = 10
    dr: dict[str, tuple[float, float]] = Field(
        default_factory=lambda: {k: (v[0], v[1]) for k, v in DRRanges().to_dict().items()}
    )
    repeats: int = Field(1, ge=1, le=MAX_REPEATS)
    exclude_nominal_contact: bool = Field(
        True,
        description="leave labels of states that already touch the scene (the task's own contacts, "
        "reason nominal_contact) out of training, validation and test metrics",
    )
    seed: int = Field(0, ge=0, le=MAX_SEED)
    sim_seed_start: SimSeed = 0
    sim_seeds: list[SimSeed] | None = Field(None, max_length=MAX_TRAJECTORIES)
    uploaded: list[Annotated[str, Field(min_length=1, max_length=96)]] = Field(
        default_factory=list, max_length=MAX_TRAJECTORIES
    )
    monitor: MonitorSettings = Field(default_factory=MonitorSettings)

    @field_validator("dr")
    @classmethod
    def _dr_valid(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        try:
            full = DRRanges.from_dict({k: list(x) for k, x in v.items()}).to_dict()
        except InputError as exc:
            raise ValueError(str(exc)) from None
        return {k: (x[0], x[1]) for k, x in full.items()}

    @model_validator(mode="after")
    def _consistent(self) -> CampaignConfig:
        if self.fine_stride > self.coarse_stride:
            raise ValueError(f"fine_stride ({self.fine_stride}) exceeds coarse_stride ({self.coarse_stride})")
        if self.acquisition == "ensemble" and self.monitor.members < 2:
            raise ValueError("acquisition 'ensemble' needs monitor.members >= 2")
        if self.n_trajectories > MAX_TRAJECTORIES:
            raise ValueError(
                f"the campaign needs {self.n_trajectories} trajectories (n_val + n_test + n0 + "
                f"iterations * n_i); the limit is {MAX_TRAJECTORIES}"
            )
        if self.sim_seed_start + self.n_trajectories > MAX_SIM_SEED:
            raise ValueError(f"sim_seed_start + trajectories exceeds the largest seed {MAX_SIM_SEED}")
        if len(set(self.uploaded)) != len(self.uploaded):
            raise ValueError("uploaded trajectory ids contain duplicates")
        if any(u.startswith(SIM_PREFIX) for u in self.uploaded):
            raise ValueError(f"uploaded ids may not start with '{SIM_PREFIX}' (reserved for simulated seeds)")
        if self.sim_seeds is not None:
            if len(set(self.sim_seeds)) != len(self.sim_seeds):
                raise ValueError("sim_seeds contain duplicates")
            if len(self.uploaded) + len(self.sim_seeds) < self.n_trajectories:
                raise ValueError(
                    f"the campaign needs {self.n_trajectories} trajectories but uploaded + sim_seeds "
                    f"give {len(self.uploaded) + len(self.sim_seeds)}"
                )
        return self

    # -- construction at the edges ------------------------------------------------------------

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CampaignConfig:
        try:
            return cls.model_validate(d)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "config"
            raise InputError(f"campaign config: {where}: {first['msg']}") from None

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    # -- derived ------------------------------------------------------------------------------

    @property
    def n_trajectories(self) -> int:
        return self.n_val + self.n_test + self.n0 + self.iterations * self.n_i

    def dr_ranges(self) -> DRRanges:
        return DRRanges.from_dict({k: list(v) for k, v in self.dr.items()})

    def rule(self) -> WindowRule:
        return WindowRule(self.coarse_stride, self.fine_stride, self.window, self.beta)

    def source_keys(self) -> list[str]:
        """Every trajectory key of the campaign, in role order."""
        return list(self._keys)

    @cached_property
    def _keys(self) -> tuple[str, ...]:
        # derived once per config (the planner asks for roles on every step)
        n_sim = max(0, self.n_trajectories - len(self.uploaded))
        seeds = (
            self.sim_seeds[:n_sim]
            if self.sim_seeds is not None
            else range(self.sim_seed_start, self.sim_seed_start + n_sim)
        )
        return tuple((list(self.uploaded) + [sim_key(s) for s in seeds])[: self.n_trajectories])

    @cached_property
    def _roles(self) -> Roles:
        keys = list(self._keys)
        v, t = self.n_val, self.n_val + self.n_test
        return Roles(val=keys[:v], test=keys[v:t], train=keys[t:])

    def roles(self) -> Roles:
        return self._roles

    def train_keys(self, iteration: int) -> list[str]:
        """Training trajectories exposed up to and including ``iteration``."""
        return self.roles().train[: self.n0 + iteration * self.n_i]

    def new_keys(self, iteration: int) -> list[str]:
        """Trajectories first used at ``iteration``."""
        train = self.roles().train
        if iteration == 0:
            return train[: self.n0]
        start = self.n0 + (iteration - 1) * self.n_i
        return train[start : start + self.n_i]

    def label_bound(self, states: Sequence[int]) -> int:
        """An upper bound on the labels this campaign requests, given each trajectory's state count
        (in role order, ``len(states) == n_trajectories``): uniform roles label every stride-th
        state, a refinement trajectory at most its coarse grid plus every fine-stride state."""
        if len(states) != self.n_trajectories:
            raise ValueError(f"need {self.n_trajectories} trajectory lengths, got {len(states)}")
        n_val, n_test = self.n_val, self.n_test
        total = 0
        for i, n in enumerate(states):
            if i < n_val:
                total += -(-n // self.val_stride)
            elif i < n_val + n_test:
                total += -(-n // self.test_stride)
            elif i < n_val + n_test + self.n0:
                total += -(-n // self.init_stride)
            else:
                total += min(n, -(-n // self.coarse_stride) + -(-n // self.fine_stride))
        return total * self.repeats


@dataclass(frozen=True)
class Roles:
    val: list[str]
    test: list[str]
    train: list[str]


class LabelKey(NamedTuple):
    """One requested rollout: which state, under which DR seed."""

    trajectory: str
    state_index: int
    dr_seed: int


def dr_seed_for(campaign_seed: int, trajectory: str, state_index: int, repeat: int) -> int:
    """A DR seed that depends only on what it labels; stable across runs and machines."""
    from prism_core.engine.labeling import derive_dr_seed  # the engine's one definition of DR seeds

    return derive_dr_seed("campaign", int(campaign_seed), trajectory, int(state_index), int(repeat))


class IterationResult(BaseModel):
    """One row of Table I: what iteration k trained on and how its monitor did on the test set."""

    model_config = ConfigDict(extra="forbid")

    iteration: int
    n_trajectories: int
    n_labels: int
    n_new_labels: int
    n_coarse: int = 0
    n_fine: int = 0
    n_triggers: int = 0
    threshold: float | None = None
    unsafe_ratio: float
    n_test: int
    test_unsafe_ratio: float | None = None
    safe_acc: float | None = None
    unsafe_acc: float | None = None
    false_safe_rate: float | None = None
    auroc: float | None = None
    #: intervals: trajectory-clustered bootstrap over the test trajectories (``ci_method``)
    safe_acc_ci: tuple[float, float] | None = None
    unsafe_acc_ci: tuple[float, float] | None = None
    false_safe_ci: tuple[float, float] | None = None
    auroc_ci: tuple[float, float] | None = None
    ci_method: str | None = None
    #: the same monitor on the validation set: what any choice of iteration may look at
    val_safe_acc: float | None = None
    val_unsafe_acc: float | None = None
    val_auroc: float | None = None
    #: why a metric is missing or weak, e.g. a test set without unsafe labels (never silent nulls)
    warnings: list[str] = Field(default_factory=list)
    #: prism version, git commit, library and scenario versions that computed the row
    provenance: dict[str, Any] | None = None

    @field_validator("*", mode="before")
    @classmethod
    def _nan_to_none(cls, v: Any) -> Any:
        return None if isinstance(v, float) and math.isnan(v) else v


# -- actions -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NeedTrajectories:
    seeds: list[int]


@dataclass(frozen=True)
class NeedLabels:
    requests: list[LabelKey]
    purpose: str


@dataclass(frozen=True)
class Train:
    iteration: int
    selection: list[LabelKey]
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Done:
    rows: list[IterationResult]


Action = NeedTrajectories | NeedLabels | Train | Done


# -- the store a runner provides -----------------------------------------------------------------


class CampaignStore(Protocol):
    """Persistence of one campaign. Trajectories, labels and monitors are immutable once put."""

    def get_trajectory(self, key: str) -> Trajectory | None: ...

    def put_trajectory(self, key: str, trajectory: Trajectory) -> None: ...

    def get_labels(self, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        """Those of ``keys`` that are stored (missing ones are simply absent)."""
        ...

    def put_labels(self, labels: Sequence[tuple[LabelKey, Label]]) -> None: ...

    def get_monitor(self, iteration: int) -> Monitor | None: ...

    def put_monitor(self, iteration: int, monitor: Monitor) -> None: ...

    def get_iteration(self, iteration: int) -> IterationResult | None: ...

    def put_iteration(self, row: IterationResult) -> None: ...


class MemoryStore:
    """A CampaignStore in dicts (tests, experiments). Counts label puts so reruns can be checked."""

    def __init__(self) -> None:
        self.trajectories: dict[str, Trajectory] = {}
        self.labels: dict[LabelKey, Label] = {}
        self.monitors: dict[int, Monitor] = {}
        self.rows: dict[int, IterationResult] = {}
        self.label_puts = 0

    def get_trajectory(self, key: str) -> Trajectory | None:
        return self.trajectories.get(key)

    def put_trajectory(self, key: str, trajectory: Trajectory) -> None:
        self.trajectories[key] = trajectory

    def get_labels(self, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        return {k: self.labels[k] for k in keys if k in self.labels}

    def put_labels(self, labels: Sequence[tuple[LabelKey, Label]]) -> None:
        for k, lab in labels:
            self.labels[LabelKey(*k)] = lab
            self.label_puts += 1

    def get_monitor(self, iteration: int) -> Monitor | None:
        return self.monitors.get(iteration)

    def put_monitor(self, iteration: int, monitor: Monitor) -> None:
        self.monitors[iteration] = monitor

    def get_iteration(self, iteration: int) -> IterationResult | None:
        return self.rows.get(iteration)

    def put_iteration(self, row: IterationResult) -> None:
        self.rows[row.iteration] = row


# -- the planner ---------------------------------------------------------------------------------


class CampaignPlanner:
    """Decides the next action from the config, the scenario's features and the store.

    It caches features and monitor scores of immutable stored data only; a fresh planner on the
    same store decides exactly the same.
    """

    def __init__(self, config: CampaignConfig, scenario: Any) -> None:
        self.cfg = config
        self.scenario = scenario
        self._features: dict[str, np.ndarray] = {}

    # -- helpers ------------------------------------------------------------------------------

    def requests(self, key: str, indices: Sequence[int] | np.ndarray) -> list[LabelKey]:
        return [
            LabelKey(key, int(i), dr_seed_for(self.cfg.seed, key, int(i), r))
            for i in indices
            for r in range(self.cfg.repeats)
        ]

    def features(self, store: CampaignStore, key: str) -> np.ndarray:
        if key not in self._features:
            traj = _require_trajectory(store, key)
            self._features[key] = np.asarray(self.scenario.features(traj.physics, traj.controller))
        return self._features[key]

    def uniform(self, store: CampaignStore, keys: Sequence[str], stride: int) -> list[LabelKey]:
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

    def refinement(self, store: CampaignStore, k: int) -> Action | tuple[list[LabelKey], dict[str, Any]]:
        """Requests of refinement iteration k >= 1, or the action needed before they are known."""
        cfg = self.cfg
        monitor = store.get_monitor(k - 1)
        if monitor is None:
            raise InputError(f"campaign store has iteration {k - 1}'s row but not its monitor")
        rule = cfg.rule()
        chosen: list[LabelKey] = []
        stats: dict[str, Any] = {"n_coarse": 0, "n_fine": 0, "n_triggers": 0}
        coarse_all: list[LabelKey] = []
        per_traj: list[tuple[str, np.ndarray]] = []
        for key in cfg.new_keys(k):
            n = len(_require_trajectory(store, key))
            coarse = uniform_indices(n, cfg.coarse_stride)
            per_traj.append((key, coarse))
            coarse_all += self.requests(key, coarse)
        if cfg.acquisition == "loss":
            missing = _missing(store, coarse_all)
            if missing:
                return NeedLabels(missing, f"iteration {k}: coarse")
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
        return chosen, stats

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
                if not isinstance(got, tuple):
                    return got
                new, stats = got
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

    def _missing_trajectories(self, store: CampaignStore, keys: Sequence[str]) -> NeedTrajectories | None:
        absent = [k for k in keys if store.get_trajectory(k) is None]
        if not absent:
            return None
        uploaded = [k for k in absent if not k.startswith(SIM_PREFIX)]
        if uploaded:
            raise InputError(f"uploaded trajectory '{uploaded[0]}' is not in the campaign store")
        return NeedTrajectories([int(k[len(SIM_PREFIX) :]) for k in absent])


def _require_trajectory(store: CampaignStore, key: str) -> Trajectory:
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


def merge_settings(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` on top of ``base``; nested settings (``monitor``, ``dr``) merge key by key and
    None means "keep the default"."""
    out = dict(base)
    for k, v in overrides.items():
        if v is None:
            continue
        out[k] = merge_settings(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def scenario_config(scenario: str, **overrides: Any) -> CampaignConfig:
    """A scenario's campaign: its own defaults (``Scenario.campaign_defaults``), then ``overrides``.

    The one place defaults come from: the API, ``prism campaign run``, the demo and the experiments
    all start here, so a campaign with only a scenario is the same campaign everywhere.
    """
    from prism_core.scenarios import get_scenario  # the registry imports MuJoCo; only needed here

    sc = get_scenario(scenario)
    settings = merge_settings(dict(sc.campaign_defaults), overrides)
    settings.pop("scenario", None)
    return CampaignConfig.from_dict({"scenario": sc.name, **settings})


def draw_for(config: CampaignConfig, key: LabelKey) -> DRDraw:
    """The DR factors of a request (a pure function of the config's ranges and the dr_seed)."""
    return DRDraw.draw(config.dr_ranges(), key.dr_seed)
