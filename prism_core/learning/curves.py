"""A trained monitor's per-epoch curves read back from its metrics (``monitor.training_curves``
writes them). Here, not in ``monitor``, so the API and the CLI read them without importing torch."""

from __future__ import annotations

from typing import Any


def member_curves(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    """Per ensemble member of a monitor's ``metrics``: epochs run, the kept epoch (0: no held-out
    split), the held-out loss there and both per-epoch curves; empty for a monitor trained before
    the curves were recorded. The one shape the CLI's JSON and the HTTP API both answer with."""
    curves = metrics.get("curves")
    if not isinstance(curves, dict):
        return []
    return [
        {
            "epochs": round(epochs),
            "best_epoch": int(best),
            "best_holdout_loss": loss,
            "train_loss": train,
            "holdout_loss": held,
        }
        for epochs, best, loss, train, held in zip(
            metrics["epochs"],
            metrics["best_epoch"],
            metrics["holdout_loss"],
            curves["train_loss"],
            curves["holdout_loss"],
            strict=True,
        )
    ]
