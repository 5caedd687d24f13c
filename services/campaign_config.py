"""The campaign's config as prism_core's CampaignConfig (the one source of defaults and checks)."""

from __future__ import annotations

from typing import Any

from prism_core.campaign import CampaignConfig


def build_config(
    scenario: str, config: dict[str, Any], seeds: list[int], trajectory_ids: list[int]
) -> CampaignConfig:
    """Merge the API's seeds / uploads into the config; raises InputError naming a bad field."""
    merged = dict(config)
    merged["scenario"] = scenario
    if seeds:
        merged["sim_seeds"] = list(seeds)
    if trajectory_ids:
        # campaign-local key of an uploaded trajectory: its id as text (see SqlCampaignStore)
        merged["uploaded"] = [str(t) for t in trajectory_ids]
    return CampaignConfig.from_dict(merged)


def load_config(stored: dict[str, Any]) -> CampaignConfig:
    return CampaignConfig.from_dict(stored)
