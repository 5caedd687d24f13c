"""`prism bench service`: service vs embedded labels/s with 1 and 2 workers (figures only)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from prism_core.cli import console, examples, friendly_errors, out, print_json
from prism_core.cli.bench_cmd import bench_app


@bench_app.command("service")
@friendly_errors
def service_cmd(
    scenario: Annotated[str, typer.Option(help="scenario whose nominal states are labeled")] = "block_brake",
    trajectories: Annotated[int, typer.Option(min=1, help="nominal seeds, simulated once up front")] = 64,
    stride: Annotated[
        int, typer.Option(min=1, help="label every stride-th state of each trajectory (10 suits g1_conveyor)")
    ] = 1,
    workers: Annotated[
        list[int] | None, typer.Option("--workers", help="worker counts to run (repeatable)")
    ] = None,
    chunk_size: Annotated[int, typer.Option(min=1, help="rollouts per job")] = 512,
    repeats: Annotated[
        int,
        typer.Option(min=1, help="measured (embedded, service) pairs per worker count, order alternating"),
    ] = 1,
    database_url: Annotated[
        str | None, typer.Option(help="database to use (default: a temporary PostgreSQL one)")
    ] = None,
    pg_admin_url: Annotated[
        str, typer.Option(help="where to create the temporary database")
    ] = "postgresql://127.0.0.1/test",
    redis_url: Annotated[str | None, typer.Option(help="default: PRISM_REDIS_URL")] = None,
    json: Annotated[bool, typer.Option("--json", help="machine-readable figures on stdout")] = False,
) -> None:
    """Labels/s through API + Redis + N workers + PostgreSQL, divided by the embedded labeler's."""
    from contextlib import nullcontext

    from services.bench.service_bench import as_dict, run, temporary_postgres
    from services.settings import Settings

    counts = tuple(workers or (1, 2))
    db = nullcontext(database_url) if database_url else temporary_postgres(pg_admin_url)
    with db as url, console.status("benchmarking the service ...") as status:
        figures = run(
            scenario=scenario,
            trajectories=trajectories,
            stride=stride,
            repeats=repeats,
            worker_counts=counts,
            chunk_size=chunk_size,
            database_url=url,
            redis_url=redis_url or Settings().redis_url,
            progress=lambda m: status.update(m),
        )
    if json:
        print_json([as_dict(f) for f in figures])
        return
    t = Table(
        title=f"prism bench service: {scenario}, {figures[0].labels} labels per run, chunks of {chunk_size}, "
        f"{repeats} pair(s) per row (medians)"
    )
    for col in ("workers", "embedded labels/s", "service labels/s", "service ÷ embedded", "ratio min–max"):
        t.add_column(col, justify="right")
    for f in figures:
        t.add_row(
            str(f.workers),
            f"{f.embedded_labels_per_s:,.0f}",
            f"{f.service_labels_per_s:,.0f}",
            f"{f.ratio:.2f}",
            f"{min(f.ratios):.2f}–{max(f.ratios):.2f}",
        )
    out.print(t)


@bench_app.command(
    "worker-start",
    epilog=examples(
        "prism bench worker-start", "prism bench worker-start --scenario g1_conveyor --repeats 5 --json"
    ),
)
@friendly_errors
def worker_start_cmd(
    scenario: Annotated[
        list[str] | None,
        typer.Option("--scenario", help="scenario set a worker serves (repeatable; default: each one alone)"),
    ] = None,
    repeats: Annotated[int, typer.Option(min=1, help="starts per scenario set")] = 3,
    redis_url: Annotated[str | None, typer.Option(help="default: PRISM_REDIS_URL")] = None,
    json: Annotated[bool, typer.Option("--json", help="machine-readable figures on stdout")] = False,
) -> None:
    """Seconds from `prism worker` process start to ready (listening on its queue)."""
    from prism_core.scenarios import available
    from services.bench.worker_start import as_dict, run
    from services.settings import Settings

    sets = [[s] for s in (scenario or available())]
    with console.status("starting workers ..."):
        figures = run(sets, repeats, redis_url or Settings().redis_url)
    if json:
        print_json([as_dict(f) for f in figures])
        return
    t = Table(title=f"prism bench worker-start: process start -> ready, {repeats} starts each (medians)")
    for col in ("scenarios", "ready after (s)", "min–max (s)", "bare python (s)", "÷ bare python"):
        t.add_column(col, justify="right")
    for f in figures:
        t.add_row(
            ", ".join(f.scenarios),
            f"{f.median:.2f}",
            f"{min(f.seconds):.2f}–{max(f.seconds):.2f}",
            f"{f.floor:.3f}",
            f"{f.median / f.floor:.0f}×",
        )
    out.print(t)
