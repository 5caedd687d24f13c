"""A campaign's config: every setting that determines it, with the bounds that keep one request
from asking for unbounded work, and where its defaults come from (``scenario_config``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from functools import cached_property
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainSerializer,
    PlainValidator,
    ValidationError,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from prism_core.campaign.keys import LabelKey, Roles
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.engine.trajectory_key import UPLOAD_DIGEST_LEN, UPLOAD_PREFIX, TrajectoryKey
from prism_core.errors import InputError
from prism_core.learning.monitor_config import MonitorConfig
from prism_core.learning.sampling import Acquisition, WindowRule


def _parse_upload(v: Any) -> TrajectoryKey:
    try:
        key = v if isinstance(v, TrajectoryKey) else TrajectoryKey.parse(v)
    except InputError as exc:  # pydantic reports ValueErrors with the field's location
        raise ValueError(str(exc)) from None
    if key.is_sim:
        raise ValueError(f"uploads are named by their content key ({UPLOAD_PREFIX}<sha40>), not {key}")
    return key


#: an uploaded trajectory in a config: its key's text in JSON, a TrajectoryKey in Python
UploadKey = Annotated[
    TrajectoryKey,
    PlainValidator(_parse_upload),
    PlainSerializer(str, return_type=str),
    WithJsonSchema({"type": "string", "pattern": f"^{UPLOAD_PREFIX}[0-9a-f]{{{UPLOAD_DIGEST_LEN}}}$"}),
]


#: upper bounds of a campaign's size fields. They keep one request from asking for unbounded work
#: (a planner step walks every trajectory of every iteration); the total label count has its own
#: cap, set by whoever runs campaigns (``PRISM_MAX_CAMPAIGN_LABELS`` in the service).
MAX_TRAJECTORIES = 10_000
MAX_ITERATIONS = 200
MAX_STRIDE = 100_000
MAX_REPEATS = 64
MAX_SEED = 2**31 - 1  # campaign seeds feed torch and numpy seeds derived as seed * 1000 + k
MAX_SIM_SEED = 2**62  # trajectory seeds are stored in 64-bit columns

Count = Annotated[int, Field(ge=1, le=MAX_TRAJECTORIES)]
Stride = Annotated[int, Field(ge=1, le=MAX_STRIDE)]
Weighting = Literal["none", "importance"]
SimSeed = Annotated[int, Field(ge=0, le=MAX_SIM_SEED)]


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
    acquisition: Acquisition = Field(
        "loss",
        description="how refinement chooses states: loss (the paper's Alg. 1), margin / ensemble "
        "(label-free), epistemic (windows where an ensemble disagrees: mutual information), "
        "uniform (every init_stride-th state of each new trajectory: the baseline as a campaign)",
    )
    n_val: Count = 3
    n_test: int = Field(3, ge=0, le=MAX_TRAJECTORIES)
    val_stride: Stride = 10
    test_stride: Stride = 10
    dr: dict[str, tuple[float, float]] = Field(
        default_factory=lambda: {k: (v[0], v[1]) for k, v in DRRanges().to_dict().items()}
    )
    repeats: int = Field(1, ge=1, le=MAX_REPEATS, description="rollouts of every chosen training state")
    val_repeats: int = Field(
        1,
        ge=1,
        le=MAX_REPEATS,
        description="rollouts of every validation state (independent DR draws): R > 1 gives each "
        "validation state a V_stop estimate; the paper's residuals use the first `repeats` of them",
    )
    test_repeats: int = Field(
        1, ge=1, le=MAX_REPEATS, description="rollouts of every test state: R > 1 makes V_stop the truth"
    )
    max_repeats: int = Field(
        1,
        ge=1,
        le=MAX_REPEATS,
        description="adaptive repeats: a refinement state whose outcomes disagree (with each other, the "
        "monitor or its neighbours) is rolled out again, up to this many rollouts (1: off)",
    )
    repeat_share: float = Field(
        0.0, ge=0, le=1, description="share of an iteration's fine budget spent on adaptive repeats"
    )
    weighting: Weighting = Field(
        "none",
        description="training weights: none (the paper), or importance (p_nom / q per label, so the "
        "training objective is the nominal distribution's however densely windows sampled)",
    )
    exclude_nominal_contact: bool = Field(
        True,
        description="leave labels of states that already touch the scene (the task's own contacts, "
        "reason nominal_contact) out of training, validation and test metrics",
    )
    seed: int = Field(0, ge=0, le=MAX_SEED)
    sim_seed_start: SimSeed = 0
    sim_seeds: list[SimSeed] | None = Field(None, max_length=MAX_TRAJECTORIES)
    uploaded: list[UploadKey] = Field(
        default_factory=list,
        max_length=MAX_TRAJECTORIES,
        description="uploaded trajectories by content key (up:<sha40>), drawn from first",
    )
    monitor: MonitorConfig = Field(default_factory=MonitorConfig)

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
        if self.acquisition in ("ensemble", "epistemic") and self.monitor.members < 2:
            raise ValueError(f"acquisition '{self.acquisition}' needs monitor.members >= 2")
        if self.repeat_share > 0 and self.repeat_cap == self.repeats:
            raise ValueError("repeat_share > 0 needs max_repeats above repeats (room to repeat)")
        if self.n_trajectories > MAX_TRAJECTORIES:
            raise ValueError(
                f"the campaign needs {self.n_trajectories} trajectories (n_val + n_test + n0 + "
                f"iterations * n_i); the limit is {MAX_TRAJECTORIES}"
            )
        if self.sim_seed_start + self.n_trajectories > MAX_SIM_SEED:
            raise ValueError(f"sim_seed_start + trajectories exceeds the largest seed {MAX_SIM_SEED}")
        if len(set(self.uploaded)) != len(self.uploaded):
            raise ValueError("uploaded trajectory keys contain duplicates")
        if self.monitor.seed != 0:
            raise ValueError("monitor.seed is set by the campaign (seed + iteration): set 'seed' instead")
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
    def repeat_cap(self) -> int:
        """Rollouts a refinement state may get: ``max_repeats``, never below ``repeats``."""
        return max(self.repeats, self.max_repeats)

    @property
    def n_trajectories(self) -> int:
        return self.n_val + self.n_test + self.n0 + self.iterations * self.n_i

    def dr_ranges(self) -> DRRanges:
        return DRRanges.from_dict({k: list(v) for k, v in self.dr.items()})

    def monitor_config(self, seed: int) -> MonitorConfig:
        """The monitor settings with a training seed (iteration k trains with ``seed + k``)."""
        return replace(self.monitor, seed=int(seed))

    def rule(self) -> WindowRule:
        return WindowRule(self.coarse_stride, self.fine_stride, self.window, self.beta)

    def source_keys(self) -> list[TrajectoryKey]:
        """Every trajectory key of the campaign, in role order."""
        return list(self._keys)

    @cached_property
    def _keys(self) -> tuple[TrajectoryKey, ...]:
        # derived once per config (the planner asks for roles on every step)
        n_sim = max(0, self.n_trajectories - len(self.uploaded))
        seeds = (
            self.sim_seeds[:n_sim]
            if self.sim_seeds is not None
            else range(self.sim_seed_start, self.sim_seed_start + n_sim)
        )
        return tuple((list(self.uploaded) + [TrajectoryKey.sim(s) for s in seeds])[: self.n_trajectories])

    @cached_property
    def _roles(self) -> Roles:
        keys = list(self._keys)
        v, t = self.n_val, self.n_val + self.n_test
        return Roles(val=keys[:v], test=keys[v:t], train=keys[t:])

    def roles(self) -> Roles:
        return self._roles

    def train_keys(self, iteration: int) -> list[TrajectoryKey]:
        """Training trajectories exposed up to and including ``iteration``."""
        return self.roles().train[: self.n0 + iteration * self.n_i]

    def new_keys(self, iteration: int) -> list[TrajectoryKey]:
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
                total += -(-n // self.val_stride) * max(self.repeats, self.val_repeats)
            elif i < n_val + n_test:
                total += -(-n // self.test_stride) * max(self.repeats, self.test_repeats)
            elif i < n_val + n_test + self.n0:
                total += -(-n // self.init_stride) * self.repeats
            else:
                # coarse grid + every fine-stride state (or, uniform acquisition, the init grid);
                # each labeled up to max_repeats times when repeated
                windows = min(n, -(-n // self.coarse_stride) + -(-n // self.fine_stride))
                total += max(windows, -(-n // self.init_stride)) * self.repeat_cap
        return total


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
