"""Which code and libraries produced a result: recorded with every report, iteration row and monitor.

A label or a figure is only reproducible together with the physics engine, the learning library and
the project commit that computed it (a new MuJoCo minor release changes contacts; a new torch changes
training). Versions are read from the installed distributions' metadata, so recording them imports
none of the libraries (a worker never pays torch's import to say which torch is installed).
"""

from __future__ import annotations

import os
import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

#: the libraries whose versions decide labels, monitors and their exported files
LIBRARIES = ("mujoco", "torch", "onnxruntime", "numpy")
#: set in images built without a .git directory (the Dockerfile passes it as a build argument)
ENV_COMMIT = "PRISM_GIT_COMMIT"


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def prism_version() -> str:
    return _version("prism-stoppability") or "unknown"


@cache
def git_commit() -> str | None:
    """The checkout's commit (``+dirty`` when it has uncommitted changes), else ``PRISM_GIT_COMMIT``."""
    root = Path(__file__).resolve().parents[1]
    if (root / ".git").exists():
        try:
            head = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
            )
            if head.returncode == 0:
                dirty = subprocess.run(
                    ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                    capture_output=True,
                    text=True,
                    timeout=5,
                )
                return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
        except (OSError, subprocess.SubprocessError):
            pass
    return os.environ.get(ENV_COMMIT) or None


@cache
def library_versions() -> dict[str, str | None]:
    return {name: _version(name) for name in LIBRARIES}


def provenance(scenario: Any = None) -> dict[str, Any]:
    """prism version, git commit, library versions and (given a scenario) its name and version."""
    out: dict[str, Any] = {
        "prism": prism_version(),
        "git_commit": git_commit(),
        "libraries": dict(library_versions()),
    }
    if scenario is not None:
        out["scenario"] = scenario.name
        out["scenario_version"] = scenario.version
    return out


def physics_tag() -> str:
    """What a cached label additionally depends on beyond (state, scenario version, DR draw)."""
    return f"mujoco-{library_versions()['mujoco']}"


def summary_line(prov: dict[str, Any]) -> str:
    """One markdown line naming the versions, for the foot of a report."""
    libs = ", ".join(f"{k} {v}" for k, v in prov["libraries"].items())
    commit = prov.get("git_commit") or "unknown commit"
    scen = f"; scenario {prov['scenario']} v{prov['scenario_version']}" if "scenario" in prov else ""
    return f"Produced by prism {prov['prism']} ({commit}) with {libs}{scen}."
