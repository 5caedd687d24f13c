"""Validate a campaign's config against prism_core's CampaignConfig (the one source of defaults)."""

from __future__ import annotations

from typing import Any


def normalize_config(config: dict[str, Any]) -> dict[str, Any]:
    """The full config with defaults filled in; raises InputError naming a bad field."""
    try:
        from prism_core.campaign import CampaignConfig
    except ImportError:  # campaign logic not installed yet: store what was given
        return dict(config)
    return _to_dict(
        CampaignConfig.from_dict(config) if hasattr(CampaignConfig, "from_dict") else CampaignConfig(**config)
    )


def _to_dict(cfg: Any) -> dict[str, Any]:
    if hasattr(cfg, "to_dict"):
        return cfg.to_dict()
    from dataclasses import asdict

    return asdict(cfg)
