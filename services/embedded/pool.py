"""The embedded runtime's local worker processes: prism_core's ``PoolExecutor`` with a pool of
its own, one process per core (``prism_core/campaign/pool.py`` runs the nominal seeds, ahead of
labeling, and the label batches; the experiments share the same code)."""

from __future__ import annotations

from prism_core.campaign.config import CampaignConfig
from prism_core.campaign.pool import PoolExecutor


class ProcessExecutor(PoolExecutor):
    """``PoolExecutor`` on ``workers`` processes (default: one per core), closed with the executor."""

    def __init__(self, config: CampaignConfig, workers: int | None = None) -> None:
        super().__init__(config, workers=workers)
