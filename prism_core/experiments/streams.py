"""Independent campaigns on one shared validation and test set: campaign r's trajectory stream.

Campaign r keeps the base config's validation and test trajectories (the first n_val + n_test
seeds) and takes its training stream from seeds ``start + n_val + n_test + r * STREAM_SPACING``
onward, so streams never overlap and campaign 0 is exactly the single campaign of the base config.
The campaign seed (DR seeds, monitor initialisation) is the base one for every campaign: the
validation and test labels are then one shared set, labeled once; campaigns still differ in every
training label and monitor because their trajectories differ.
"""

from __future__ import annotations

from prism_core.campaign.config import CampaignConfig
from prism_core.errors import InputError

#: seeds between the starts of two campaigns' training streams (more than any campaign needs)
STREAM_SPACING = 10_000
MAX_CAMPAIGNS = 64


def campaign_config(base: CampaignConfig, r: int) -> CampaignConfig:
    """Campaign ``r`` (0-based) of a repeated experiment on ``base``."""
    if base.sim_seeds is not None or base.uploaded:
        raise InputError("repeated campaigns need simulated trajectories from sim_seed_start (no sim_seeds)")
    if not 0 <= r < MAX_CAMPAIGNS:
        raise InputError(f"campaign index must be in [0, {MAX_CAMPAIGNS}), got {r}")
    if r == 0:  # the base campaign itself (same keys; an embedded store resumes it unchanged)
        return base
    n_train = base.n0 + base.iterations * base.n_i
    if n_train > STREAM_SPACING:
        raise InputError(f"a campaign of {n_train} training trajectories exceeds the stream spacing")
    start = base.sim_seed_start
    shared = list(range(start, start + base.n_val + base.n_test))
    first = start + base.n_val + base.n_test + r * STREAM_SPACING
    return CampaignConfig.from_dict(
        base.to_dict() | {"sim_seeds": shared + list(range(first, first + n_train))}
    )
