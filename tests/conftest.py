"""Shared test set-up.

G1 tests need the Unitree assets: on CI and on this machine PRISM_ASSETS points at the offline mirror
(`.ci/run` sets it); elsewhere they come from the download cache (`prism assets fetch`). A missing asset
is a failure with the asset module's own message, not a skip: a green run must mean the G1 was tested.
"""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "disable")


@pytest.fixture(scope="session")
def g1_assets():
    from prism_core.assets import g1_asset_dir

    return g1_asset_dir()
