"""`prism bench rollouts`: labeling throughput vs bare physics, side by side in one run."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from prism_core.cli import app, console, examples, friendly_errors, out, print_json
from prism_core.engine.bench import run_bench
from prism_core.engine.trajectory import Trajectory
from prism_core.scenarios import get_scenario

bench_app = typer.Typer(help="Benchmarks (figures only; nothing is asserted).")
app.add_typer(bench_app, name="bench")


@bench_app.command(
    "rollouts",
    epilog=examples("prism bench rollouts --scenario g1_conveyor", "prism bench rollouts --json"),
)
@friendly_errors
def rollouts_cmd(
    scenario: str = typer.Option("g1_conveyor", "--scenario", help="Scenario to benchmark."),
    states: int = typer.Option(1024, "--states", help="Trigger states (one rollout each)."),
    slots: int | None = typer.Option(None, "--slots", help="Rollouts in flight (default N/8, 16..256)."),
    nthread: int | None = typer.Option(None, "--nthread", help="Physics threads (default: all cores)."),
    groups: int = typer.Option(1, "--groups", help="1, or 2 to overlap physics with Python work."),
    dr: bool = typer.Option(True, "--dr/--no-dr", help="Domain randomization of the rollouts."),
    rounds: int = typer.Option(2, "--rounds", help="Labeling chunks, each followed by a bare measurement."),
    trajectory: list[Path] | None = typer.Option(
        None, "--trajectory", help="Take trigger states from these files instead of running nominal seeds."
    ),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable figures on stdout."),
) -> None:
    """Bare physics steps/s vs steps/s while labeling (efficiency_ratio), rollouts/s, time shares."""
    from prism_core.errors import InputError

    if groups not in (1, 2):
        raise InputError(f"--groups must be 1 or 2, got {groups}")
    if states < 1 or rounds < 1:
        raise InputError(f"--states and --rounds must be >= 1, got {states} and {rounds}")
    sc = get_scenario(scenario)
    trajs = None
    if trajectory:
        trajs = [Trajectory.load(p) for p in trajectory]
        for traj in trajs:
            sc.check_trajectory(traj)
    with console.status(f"benchmarking {scenario} rollouts ..."):
        r = run_bench(sc, states=states, slots=slots, nthread=nthread, groups=groups, dr=dr,
                      rounds=rounds, trajectories=trajs)
    if as_json:
        print_json(r)
        return
    t = Table(title=f"prism bench rollouts: {r['scenario']} ({r['states']} rollouts, {r['slots']} slots, "
                    f"{r['nthread']} threads, groups {r['groups']})")
    t.add_column("figure")
    t.add_column("value", justify="right")
    rows = [
        ("bare physics steps/s (same rollouts replayed, all cores)", f"{r['bare_steps_per_s']:,.0f}"),
        ("  reference: Batch.step, control held", f"{r['bare_held_ctrl_steps_per_s']:,.0f}"),
        ("physics steps/s while labeling", f"{r['labeling_steps_per_s']:,.0f}"),
        ("  inside Batch.rollout only", f"{r['physics_steps_per_s_inside_rollout']:,.0f}"),
        ("labeling rollouts/s", f"{r['rollouts_per_s']:,.1f}"),
        ("slot occupancy (active / slots per period)", f"{r['slot_occupancy']:.1%}"),
        ("physics steps simulated per rollout", f"{r['steps_per_rollout']:.0f} (T_max = {r['t_max_steps']})"),
        ("steps to decision per rollout", f"{r['steps_to_decision_per_rollout']:.0f}"),
        ("time share: physics", f"{r['shares']['physics']:.1%}"),
        ("time share: controller / policy", f"{r['shares']['controller']:.1%}"),
        ("time share: judge", f"{r['shares']['judge']:.1%}"),
        ("time share: other (refill, bookkeeping)", f"{r['shares']['other']:.1%}"),
        ("peak memory (max RSS)", f"{r['peak_rss_mb']:.0f} MB"),
        ("[bold]efficiency ratio[/]", f"[bold]{r['efficiency_ratio']:.3f}[/]"),
    ]
    for k, v in rows:
        t.add_row(k, v)
    out.print(t)


@bench_app.command(
    "planning",
    epilog=examples("prism bench planning", "prism bench planning --iterations 17 --json"),
)
@friendly_errors
def planning_cmd(
    scenario: str = typer.Option("block_brake", "--scenario", help="Scenario of the campaign planned."),
    iterations: int = typer.Option(17, "--iterations", help="Refinement iterations K."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable figures on stdout."),
) -> None:
    """Planner time per iteration as K grows (the ratio of iteration K's to iteration 1's)."""
    from prism_core.campaign.plan_bench import planning_times, table
    from prism_core.errors import InputError

    if iterations < 1:
        raise InputError(f"--iterations must be >= 1, got {iterations}")
    with console.status(f"planning a {scenario} campaign of K = {iterations} ..."):
        r = planning_times(scenario, iterations)
    print_json(r) if as_json else out.print(table(r), highlight=False)
