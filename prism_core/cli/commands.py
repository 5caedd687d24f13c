"""Imports every core command module so that each registers itself on the app."""

from prism_core.cli.plugins import import_present

import_present(
    "prism_core.cli.assets_cmd",
    "prism_core.cli.nominal_cmd",
    "prism_core.cli.label_cmd",
    "prism_core.cli.bench_cmd",
    "prism_core.cli.learn_cmd",
    "prism_core.cli.logs_cmd",
    "prism_core.cli.deploy_cmd",
    "prism_core.cli.replay_cmd",
)
