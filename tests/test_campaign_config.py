"""The campaign config: bounded sizes, finite numbers, scenario-owned defaults, an honest work bound."""

from __future__ import annotations

import math

import pytest

from prism_core.campaign.config import MAX_TRAJECTORIES, CampaignConfig, scenario_config
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.errors import InputError
from prism_core.scenarios import get_scenario

HUGE = 10**9


@pytest.mark.parametrize(
    "field", ["n0", "n_i", "iterations", "n_val", "n_test", "repeats", "window", "init_stride"]
)
def test_every_size_field_has_an_upper_bound_named_in_the_error(field):
    with pytest.raises(InputError, match=rf"campaign config: {field}: .*less than or equal"):
        CampaignConfig.from_dict({"scenario": "block_brake", field: HUGE})


@pytest.mark.parametrize(
    ("monitor", "where"),
    [
        ({"max_epochs": HUGE}, "monitor.max_epochs"),
        ({"hidden": [10**6, 10**6]}, "monitor.hidden.0"),
        ({"hidden": [0]}, "monitor.hidden.0"),
        ({"hidden": [-4]}, "monitor.hidden.0"),
        ({"hidden": []}, "monitor.hidden"),
        ({"hidden": [8] * 20}, "monitor.hidden"),
        ({"members": 1000}, "monitor.members"),
        ({"lr": float("nan")}, "monitor.lr"),
        ({"lr": float("inf")}, "monitor.lr"),
    ],
)
def test_monitor_settings_are_bounded_and_finite(monitor, where):
    with pytest.raises(InputError, match=rf"campaign config: {where}:"):
        CampaignConfig.from_dict({"scenario": "block_brake", "monitor": monitor})


def test_seeds_fit_their_columns_and_numbers_are_finite():
    for bad in ({"seed": 10**30}, {"sim_seed_start": 2**63}, {"sim_seeds": [2**63]}):
        with pytest.raises(InputError, match="less than or equal"):
            CampaignConfig.from_dict({"scenario": "block_brake", **bad})
    for bad in ({"alpha": math.nan}, {"delta": math.inf}, {"beta": -math.inf}):
        with pytest.raises(InputError, match="campaign config"):
            CampaignConfig.from_dict({"scenario": "block_brake", **bad})


def test_the_total_number_of_trajectories_is_capped():
    with pytest.raises(InputError, match=f"the limit is {MAX_TRAJECTORIES}"):
        CampaignConfig.from_dict({"scenario": "block_brake", "iterations": 200, "n_i": 100})


def test_api_cli_and_experiments_share_the_scenario_defaults():
    sc = get_scenario("g1_conveyor")
    cfg = scenario_config("g1_conveyor")
    for key, value in sc.campaign_defaults.items():
        assert getattr(cfg, key) == value
    # overrides replace single settings; nested monitor settings merge key by key
    tuned = scenario_config("g1_conveyor", iterations=2, monitor={"max_epochs": 5}, n0=None)
    assert (tuned.iterations, tuned.n0, tuned.monitor.max_epochs) == (2, cfg.n0, 5)
    assert tuned.monitor.hidden == cfg.monitor.hidden
    with pytest.raises(InputError, match="unknown scenario"):
        scenario_config("no_such")


def test_label_bound_is_an_upper_bound_of_what_a_campaign_requests():
    cfg = scenario_config(
        "block_brake", n0=2, n_i=2, iterations=2, n_val=2, n_test=2, monitor={"max_epochs": 10}
    )
    sc = get_scenario("block_brake")
    store = MemoryStore()
    done = drive(CampaignPlanner(cfg, sc), store, LocalExecutor(sc, cfg, nthread=1))
    assert done is not None
    lengths = [len(store.trajectories[k]) for k in cfg.source_keys()]
    bound = cfg.label_bound(lengths)
    assert len(store.labels) <= bound
    # and not wildly loose: uniform roles are exact, refinement at most every fine-stride state
    assert bound <= cfg.label_bound([sc.max_nominal_states] * cfg.n_trajectories)
    assert max(lengths) <= sc.max_nominal_states


@pytest.mark.parametrize("bad", ["17", "sim-3", "up:xyz", "robot-log-a"])
def test_uploaded_trajectories_are_named_by_content_key_only(bad):
    # a row id ("17") is no name of an upload, and never a seed
    with pytest.raises(InputError, match=r"campaign config: uploaded\.0:"):
        CampaignConfig.from_dict({"scenario": "block_brake", "uploaded": [bad]})
    key = TrajectoryKey.upload("0123456789abcdef" * 4)
    cfg = CampaignConfig.from_dict({"scenario": "block_brake", "uploaded": [str(key)]})
    assert cfg.uploaded == [key] and cfg.roles().val[0] == key
    assert cfg.to_dict()["uploaded"] == [str(key)]
    assert CampaignConfig.from_dict(cfg.to_dict()) == cfg


def test_the_monitor_section_is_the_training_config_and_its_seed_the_campaigns():
    cfg = CampaignConfig.from_dict({"scenario": "block_brake", "seed": 4, "monitor": {"hidden": [8]}})
    trained = cfg.monitor_config(cfg.seed + 2)
    assert (trained.hidden, trained.seed, trained.lr) == ((8,), 6, cfg.monitor.lr)
    with pytest.raises(InputError, match=r"monitor\.seed is set by the campaign"):
        CampaignConfig.from_dict({"scenario": "block_brake", "monitor": {"seed": 1}})
