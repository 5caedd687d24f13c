"""`prism assets fetch | verify | path`: the pinned G1 model and policy."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from prism_core import assets
from prism_core.cli import app, friendly_errors, out, print_json

assets_app = typer.Typer(help="The pinned Unitree G1 model and velocity policy (download, check, locate).")
app.add_typer(assets_app, name="assets")


@assets_app.command("fetch")
@friendly_errors
def fetch_cmd(
    timeout: float = typer.Option(30.0, help="Seconds per download before giving up."),
    into: Path | None = typer.Option(
        None,
        help="Download into DIR/unitree_g1 instead of the cache (ignores PRISM_ASSETS); "
        "DIR can then be used as PRISM_ASSETS, e.g. a shared docker volume.",
        file_okay=False,
        metavar="DIR",
    ),
) -> None:
    """Download the pinned files into the user cache (or verify the PRISM_ASSETS mirror)."""
    with Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), transient=True
    ) as progress:
        task = progress.add_task("G1 assets", total=len(assets.G1_FILES))
        path = assets.fetch(timeout=timeout, on_file=lambda f, status: progress.advance(task), into=into)
    out.print(f"G1 assets ready: {path}", highlight=False)


@assets_app.command("verify")
@friendly_errors
def verify_cmd(as_json: bool = typer.Option(False, "--json", help="Machine-readable result.")) -> None:
    """Check every pinned file's sha256; exit non-zero naming what is missing or corrupted."""
    path = assets.g1_asset_dir()
    if as_json:
        n = len(assets.G1_FILES)
        print_json({"path": str(path), "files": n, "ok": True, "commit": assets.UPSTREAM_COMMIT})
    else:
        out.print(f"{len(assets.G1_FILES)} files OK in {path} (commit {assets.UPSTREAM_COMMIT[:12]})")


@assets_app.command("path")
@friendly_errors
def path_cmd() -> None:
    """Print the verified G1 asset directory."""
    out.print(str(assets.g1_asset_dir()), highlight=False, soft_wrap=True)
