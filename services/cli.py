"""Entry point of the `prism` console script: the core commands plus the service commands."""

from __future__ import annotations

import ctypes.util
import os
import sys

# before mujoco is first imported (it picks its GL backend then): replays render offscreen, and a
# headless Linux machine has EGL, not a display. Only where libEGL exists: mujoco would otherwise
# fail to import at all (a machine without it renders nothing, and says so on the first replay)
if sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"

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
