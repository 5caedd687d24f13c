"""Entry point of the `prism` console script: the core commands plus the service commands."""

from __future__ import annotations

from prism_core.cli import app
from prism_core.cli.plugins import import_present

import_present(
    "services.embedded.cli",
    "services.api.cli",
    "services.worker.cli",
    "services.trainer.cli",
    "services.bench.cli",
    "services.upload_cli",
)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
