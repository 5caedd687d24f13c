"""The campaign's config as prism_core's CampaignConfig, from the scenario's own defaults."""

from __future__ import annotations

from typing import Any

from prism_core.campaign import CampaignConfig, scenario_config


def build_config(
    scenario: str, settings: dict[str, Any], seeds: list[int], trajectory_ids: list[int]
) -> CampaignConfig:
    """The scenario's defaults, the client's settings, its seeds and uploads; raises InputError
    naming a bad field (the same path as ``prism campaign run``, so both run the same campaign)."""
    owned: dict[str, Any] = {}
    if seeds:
        owned["sim_seeds"] = list(seeds)
    if trajectory_ids:
        # campaign-local key of an uploaded trajectory: its id as text (see SqlCampaignStore)
        owned["uploaded"] = [str(t) for t in trajectory_ids]
    return scenario_config(scenario, **settings, **owned)


def load_config(stored: dict[str, Any]) -> CampaignConfig:
    return CampaignConfig.from_dict(stored)
