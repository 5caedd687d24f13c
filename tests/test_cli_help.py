"""`prism --version` names the versions behind results; every example in a command's help is valid."""

from __future__ import annotations

import shlex
from importlib import metadata

import typer
from typer.testing import CliRunner

from services.cli import app


def _commands(group, prefix: tuple[str, ...] = ()):
    # typer ships its own click: tell groups by their sub-commands, not by class
    for name, cmd in group.commands.items():
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, (*prefix, name))
        else:
            yield (*prefix, name), cmd


def test_version_names_prism_and_the_libraries_behind_results():
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert f"prism {metadata.version('prism-stoppability')}" in result.output
    for lib in ("mujoco", "torch", "onnxruntime", "numpy"):
        assert f"{lib} {metadata.version(lib)}" in result.output


def test_the_main_commands_show_examples_that_parse():
    root = typer.main.get_command(app)
    with_examples = {}
    for path, cmd in _commands(root):
        epilog = cmd.epilog or ""
        if "Examples:" in epilog:
            lines = [ln.strip() for ln in epilog.splitlines() if ln.strip().startswith("prism ")]
            with_examples[" ".join(path)] = lines
    for main in ("label", "nominal", "demo", "campaign run", "experiment refine", "train", "calibrate"):
        assert with_examples.get(main), f"`prism {main} --help` shows no example"
    runner = CliRunner()
    for name, lines in with_examples.items():
        for line in lines:
            argv = shlex.split(line)[1:]
            # --help after the example's options: click rejects an unknown option or command first
            result = runner.invoke(app, [*argv, "--help"])
            assert result.exit_code == 0, f"`{line}` (from `prism {name} --help`): {result.output}"
