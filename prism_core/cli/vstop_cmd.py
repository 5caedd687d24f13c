"""`prism experiment vstop`: methods judged against V_stop at equal rollouts (issue 22's study)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from prism_core.cli import examples, friendly_errors, print_json
from prism_core.cli.learn_cmd import (
    CACHE,
    NTHREAD,
    OUT,
    SCENARIO,
    _cache,
    _config,
    experiment_app,
    parse_settings,
)
from prism_core.cli.progress import stage_progress
from prism_core.errors import InputError


@experiment_app.command(
    "vstop",
    epilog=examples(
        "prism experiment vstop --scenario g1_warehouse --out docs/results/g1_warehouse_vstop",
        "prism experiment vstop --scenario block_brake_random --campaign-seeds 2 --iterations 4 "
        "--out /tmp/vstop",
    ),
)
@friendly_errors
def vstop_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    campaign_seeds: int = typer.Option(
        5, "--campaign-seeds", help="Independent campaigns (trajectory streams)."
    ),
    ablation_campaigns: int = typer.Option(
        2, "--ablation-campaigns", help="How many of them also run the ablations (no repeats, no weights)."
    ),
    iterations: int | None = typer.Option(
        None, "--iterations", help="Refinement iterations K (default: scenario's)."
    ),
    truth_repeats: int = typer.Option(
        8, "--truth-repeats", help="Rollouts of every validation and test state."
    ),
    seed_start: int | None = typer.Option(
        None, "--seed-start", help="First simulated seed (validation, then test, then the training streams)."
    ),
    settings: list[str] = typer.Option(
        [], "--set", help="Any campaign setting, FIELD=VALUE (repeatable; monitor.FIELD for the monitor's)."
    ),
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
    as_json: bool = typer.Option(False, "--json", help="Print the JSON result instead of the tables."),
) -> None:
    """Uniform, the paper's loss and the epistemic method at equal simulated rollouts, each
    monitor judged against V_stop on validation and test states rolled out R times."""
    from prism_core.campaign.config import merge_settings
    from prism_core.experiments.streams import MAX_CAMPAIGNS
    from prism_core.experiments.vstop import study

    if not 1 <= campaign_seeds <= MAX_CAMPAIGNS:
        raise InputError(f"--campaign-seeds must be between 1 and {MAX_CAMPAIGNS}, got {campaign_seeds}")
    if not 0 <= ablation_campaigns <= campaign_seeds:
        raise InputError(f"--ablation-campaigns must be between 0 and --campaign-seeds ({campaign_seeds})")
    if truth_repeats < 2:
        raise InputError(
            f"--truth-repeats must be at least 2 (V_stop needs repeated rollouts), got {truth_repeats}"
        )
    cfg = _config(
        scenario,
        **merge_settings(parse_settings(settings), {"iterations": iterations, "sim_seed_start": seed_start}),
    )
    with stage_progress() as p:
        data = study(
            cfg,
            out_dir,
            cache_dir=_cache(cache),
            campaign_seeds=campaign_seeds,
            ablation_campaigns=ablation_campaigns,
            truth_repeats=truth_repeats,
            nthread=nthread,
            progress=p,
        )
    if as_json:
        print_json(data)
    else:
        sys.stdout.write((out_dir / "vstop.md").read_text())
