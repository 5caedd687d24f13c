"""Start-up check: every scenario a process serves has its pinned assets, or one clear line.

The API, the trainer and the worker call it first, before any database or Redis check: a missing
asset is a deployment error that needs no backend to find, and a process that started without it
would only fail later, job by job. It builds the scenario objects (cached, reused when serving)
but no MuJoCo model, and imports no torch.
"""

from __future__ import annotations

from collections.abc import Iterable

from prism_core.errors import AssetError
from prism_core.scenarios import get_scenario


def check_scenario_assets(names: Iterable[str], *, chosen_by: str = "PRISM_SCENARIOS") -> None:
    """Raise AssetError naming the first scenario whose assets are missing or corrupted.

    ``chosen_by`` names where ``names`` came from, for the hint on serving without it.
    """
    for name in names:
        for need in get_scenario(name).required_assets():
            try:
                need.locate()
            except AssetError as exc:
                raise AssetError(
                    f"scenario '{name}' needs {need.title}: {exc} (or leave '{name}' out of {chosen_by})"
                ) from None
