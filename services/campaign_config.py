"""The campaign's config as prism_core's CampaignConfig, from the scenario's own defaults."""

from __future__ import annotations

from typing import Any

from prism_core.campaign.config import CampaignConfig, scenario_config
from prism_core.engine.trajectory_key import TrajectoryKey


def build_config(
    scenario: str, settings: dict[str, Any], seeds: list[int], uploads: list[TrajectoryKey]
) -> CampaignConfig:
    """The scenario's defaults, the client's settings, its seeds and uploads (by content key, never
    by row id: DR seeds hash the key); raises InputError naming a bad field (the same path as
    ``prism campaign run``, so both run the same campaign)."""
    owned: dict[str, Any] = {}
    if seeds:
        owned["sim_seeds"] = list(seeds)
    if uploads:
        owned["uploaded"] = [str(k) for k in uploads]
    return scenario_config(scenario, **settings, **owned)


def load_config(stored: dict[str, Any]) -> CampaignConfig:
    return CampaignConfig.from_dict(stored)
