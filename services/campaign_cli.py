"""`prism campaign list` and `prism campaign status ID`: a running coordinator's campaigns, read over
HTTP with a read key (the embedded `prism campaign run` needs no server; these need one)."""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from prism_core.cli import examples, friendly_errors, print_json
from prism_core.errors import InputError, PrismError
from services.embedded.cli import campaign_app

out = Console()  # tables go to stdout; errors to stderr (friendly_errors)

DEFAULT_URL = "http://127.0.0.1:8000"
UrlOpt = Annotated[str, typer.Option("--url", help="coordinator base URL")]
KeyOpt = Annotated[
    str | None, typer.Option("--key", envvar="PRISM_API_KEY", help="API key (the read scope is enough)")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="print the server's JSON answer")]


class CoordinatorError(PrismError):
    """The coordinator could not be reached, refused the key, or answered with an error."""


def get_json(
    url: str, path: str, key: str | None, params: dict[str, Any] | None = None, *, missing_ok: bool = False
) -> Any:
    """GET ``path`` from the coordinator at ``url``; any failure becomes one clear error (exit 2),
    but a 404 is None with ``missing_ok``."""
    import httpx

    if not key:
        raise InputError("no API key: pass --key or set PRISM_API_KEY")
    try:
        r = httpx.get(
            url.rstrip("/") + path, params=params, headers={"Authorization": f"Bearer {key}"}, timeout=30
        )
    except httpx.InvalidURL as exc:
        raise InputError(f"bad --url {url!r}: {exc}") from None
    except httpx.UnsupportedProtocol:
        raise InputError(f"bad --url {url!r}: it must start with http:// or https://") from None
    except httpx.TransportError as exc:
        raise CoordinatorError(
            f"cannot reach the coordinator at {url}: {exc or type(exc).__name__} (is `prism api` running?)"
        ) from None
    if r.status_code in (401, 403):
        raise CoordinatorError(
            f"the coordinator at {url} refused the API key ({r.status_code}): {_detail(r)}"
        )
    if r.status_code == 404 and missing_ok:
        return None
    if r.status_code >= 400:
        raise CoordinatorError(f"{path}: {r.status_code} {_detail(r)}")
    return r.json()


def _detail(r: Any) -> str:
    try:
        detail = r.json().get("detail", r.text)
    except (ValueError, AttributeError):
        return str(r.text).strip()[:500] or str(r.reason_phrase)
    return str(detail) if isinstance(detail, str) else json.dumps(detail)


def _chunks(c: dict[str, int]) -> str:
    return f"{c['queued']}/{c['started']}/{c['finished']}/{c['failed']}"


@campaign_app.command(
    "list",
    help="List a coordinator's campaigns with their progress (GET /v1/campaigns/status).",
    epilog=examples("prism campaign list", "prism campaign list --status running --url http://host:8000"),
)
@friendly_errors
def list_cmd(
    url: UrlOpt = DEFAULT_URL,
    key: KeyOpt = None,
    status: Annotated[str | None, typer.Option(help="only campaigns in this status")] = None,
    limit: Annotated[int, typer.Option(min=1, help="campaigns per page")] = 100,
    as_json: JsonOpt = False,
) -> None:
    params: dict[str, Any] = {"limit": limit}
    if status:
        params["status"] = status
    page = get_json(url, "/v1/campaigns/status", key, params)
    if as_json:
        print_json(page)
        return
    table = Table(title=f"campaigns ({len(page['items'])} of {page['total']})")
    for col in (
        "id",
        "name",
        "scenario",
        "status",
        "iter",
        "labels",
        "safe",
        "chunks q/s/f/failed",
        "updated",
    ):
        table.add_column(col, justify="right" if col in ("id", "iter", "labels", "safe") else "left")
    for c in page["items"]:
        table.add_row(
            str(c["id"]),
            c["name"],
            c["scenario"],
            c["status"],
            str(c["current_iteration"]),
            str(c["labels"]),
            str(c["safe"]),
            _chunks(c["chunks"]),
            c["updated_at"][:19],
        )
    out.print(table)


@campaign_app.command(
    "status",
    help="One campaign of a coordinator: status, counters, its latest monitor's epochs, per-iteration rows.",
    epilog=examples("prism campaign status 3", "prism campaign status 3 --json"),
)
@friendly_errors
def status_cmd(
    campaign_id: Annotated[int, typer.Argument(metavar="ID", help="the campaign's id")],
    url: UrlOpt = DEFAULT_URL,
    key: KeyOpt = None,
    as_json: JsonOpt = False,
) -> None:
    c = get_json(url, f"/v1/campaigns/{campaign_id}", key)
    if as_json:
        print_json(c)
        return
    curves = get_json(url, f"/v1/campaigns/{campaign_id}/monitor/curves", key, missing_ok=True)
    head = Table(title=f"campaign {c['id']} {c['name']}", show_header=False)
    head.add_column("field")
    head.add_column("value")
    for field, value in (
        ("scenario", f"{c['scenario']} (v{c['scenario_version']})"),
        ("status", c["status"]),
        ("iteration", str(c["current_iteration"])),
        ("labels", str(c["labels"])),
        ("chunks q/s/f/failed", _chunks(c["chunks"])),
        ("updated", c["updated_at"][:19]),
        ("error", c["error"] or "-"),
        ("monitor", _monitor_cell(curves)),
    ):
        head.add_row(field, value)
    out.print(head)
    for w in c.get("warnings", []):
        out.print(f"warning: {w}", highlight=False, soft_wrap=True)
    rows = c.get("iterations") or []
    if rows:
        out.print(iteration_table(rows))


def iteration_table(rows: list[dict[str, Any]]) -> Table:
    """Table I's columns of the iteration rows, not all ~37 of a row: at 80 columns (a pipe, a
    log) those rendered as empty slivers."""
    cols = [col for col in ITERATION_COLUMNS if col in rows[0]]
    table = Table(title="iterations (every column: --json)")
    for col in cols:
        table.add_column(col)
    for row in rows:
        table.add_row(*(_cell(row.get(col)) for col in cols))
    return table


ITERATION_COLUMNS = ("k", "n_labels", "n_rollouts", "unsafe_ratio", "safe_acc", "unsafe_acc", "auroc")


def _monitor_cell(curves: dict[str, Any] | None) -> str:
    """The latest monitor's training in a few words: epochs run and the epoch early stopping kept."""
    if curves is None:
        return "none yet"
    head = f"iteration {curves['iteration']}"
    members = curves["members"]
    if not members:
        return f"{head} (trained before per-epoch curves were recorded)"
    parts = [
        f"{m['epochs']} epochs, "
        + (f"best epoch {m['best_epoch']}" if m["best_epoch"] else "no held-out split")
        for m in members
    ]
    return f"{head}: " + "; ".join(parts if len(parts) == 1 else [f"#{i} {p}" for i, p in enumerate(parts)])


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "-" if v is None else str(v)
