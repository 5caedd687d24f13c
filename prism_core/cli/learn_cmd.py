"""`prism experiment refine|real|dr|stride|alpha`, `prism train`, `prism calibrate`: the learning layer."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import typer

from prism_core.cli import app, console, examples, friendly_errors, print_json, say, scenario_help
from prism_core.cli.nominal_cmd import parse_seeds
from prism_core.cli.progress import stage_progress
from prism_core.cli.training_curves import curve_lines
from prism_core.errors import InputError
from prism_core.finite import finite_or_none
from prism_core.learning.curves import member_curves

if TYPE_CHECKING:  # the campaign layer and torch are imported only by the commands that use them
    import numpy as np

    from prism_core.campaign.config import CampaignConfig
    from prism_core.engine.trajectory_key import TrajectoryKey
    from prism_core.experiments.common import LabelingSession
    from prism_core.learning.calibrate_monitor import ValidationCalibration
    from prism_core.learning.monitor import Monitor
    from prism_core.learning.reliability import CalibrationMap

#: below this many trajectories the state-level bound overstates its confidence (correlated states)
MIN_CALIBRATION_TRAJECTORIES = 20

experiment_app = typer.Typer(
    help="Reproduce the paper's tables and figures (JSON + markdown + PNG).", no_args_is_help=True
)
app.add_typer(experiment_app, name="experiment")


def _cache(cache: Path | None) -> Path:
    from prism_core.experiments.common import default_cache_dir

    return cache or default_cache_dir()


def _config(scenario: str, **kw: Any) -> CampaignConfig:
    from prism_core.campaign.config import scenario_config

    return scenario_config(scenario, **kw)  # an unknown name fails here, listing the known ones


def parse_settings(items: list[str]) -> dict[str, Any]:
    """``--set FIELD=VALUE`` items as campaign overrides; VALUE is read as JSON where it parses
    (numbers, true/false, lists), else as a string; ``monitor.FIELD`` nests."""
    out: dict[str, Any] = {}
    for item in items:
        name, eq, text = item.partition("=")
        if not eq or not name.strip() or not text.strip():
            raise InputError(f"--set takes FIELD=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        *parents, leaf = name.strip().split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def _show(md_path: Path) -> None:
    sys.stdout.write(md_path.read_text())  # plain: rich would re-wrap the table rows


SCENARIO = typer.Option(..., "--scenario", help=scenario_help())
OUT = typer.Option(..., "--out", help="Directory for the report (created).")
CACHE = typer.Option(None, "--cache", help="Label cache directory (default $PRISM_CACHE or ~/.cache/prism).")
SEED = typer.Option(0, "--seed", help="Campaign seed (DR seeds, monitor init).")
NTHREAD = typer.Option(
    None, "--nthread", help="Processes for nominal runs and labels (default: all cores; 1: in-process)."
)
N_TRAIN = typer.Option(None, "--n-train", help="Training trajectories (default: per scenario).")


@experiment_app.command(
    "refine",
    epilog=examples(
        "prism experiment refine --scenario g1_conveyor --out results/refine",
        "prism experiment refine --scenario block_brake --iterations 4 --out /tmp/refine --json",
        "prism experiment refine --scenario g1_conveyor --campaign-seeds 5 --json --out results/g1",
    ),
)
@friendly_errors
def refine_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    iterations: int | None = typer.Option(None, "--iterations", help="Refinement iterations K (paper 17)."),
    n0: int | None = typer.Option(None, "--n0", help="Initial trajectories (paper 3)."),
    n_i: int | None = typer.Option(None, "--n-i", help="New trajectories per iteration (paper 3)."),
    n_test: int | None = typer.Option(None, "--n-test", help="Held-out test trajectories."),
    compare: str = typer.Option("", "--compare", help="Also run label-free acquisitions: margin,ensemble."),
    campaign_seeds: int = typer.Option(
        1, "--campaign-seeds", help="Independent campaigns (own trajectory streams, one shared test set)."
    ),
    compare_campaigns: int | None = typer.Option(
        None, "--compare-campaigns", help="How many of the campaigns also run --compare (default all)."
    ),
    test_stride: int | None = typer.Option(None, "--test-stride", help="Label every n-th test state."),
    settings: list[str] = typer.Option(
        [],
        "--set",
        help="Any campaign setting, FIELD=VALUE (repeatable; monitor.FIELD for the monitor's): "
        "delta, beta, window, coarse_stride, fine_stride, monitor.label_smoothing, ...",
    ),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
    as_json: bool = typer.Option(False, "--json", help="Print the JSON result instead of the table."),
) -> None:
    """Table I over repeated campaigns: PRISM vs uniform at matched volume and exposure, the
    pre-registered headline, the calibrated V̂ and the risk at the button."""
    from prism_core.campaign.config import merge_settings
    from prism_core.experiments.refine import refine
    from prism_core.experiments.streams import MAX_CAMPAIGNS

    extra = tuple(a.strip() for a in compare.split(",") if a.strip())
    bad = [a for a in extra if a not in ("margin", "ensemble")]
    if bad:
        raise InputError(f"--compare takes margin and/or ensemble, got {bad[0]!r}")
    if not 1 <= campaign_seeds <= MAX_CAMPAIGNS:
        raise InputError(f"--campaign-seeds must be between 1 and {MAX_CAMPAIGNS}, got {campaign_seeds}")
    if compare_campaigns is not None and not 0 <= compare_campaigns <= campaign_seeds:
        raise InputError(f"--compare-campaigns must be between 0 and --campaign-seeds ({campaign_seeds})")
    cfg = _config(
        scenario,
        **merge_settings(
            parse_settings(settings),
            dict(iterations=iterations, n0=n0, n_i=n_i, n_test=n_test, test_stride=test_stride, seed=seed),
        ),
    )
    with stage_progress() as p:
        data = refine(
            cfg,
            out_dir,
            cache_dir=_cache(cache),
            acquisitions=("loss", *extra),
            campaign_seeds=campaign_seeds,
            compare_campaigns=compare_campaigns,
            nthread=nthread,
            progress=p,
        )
    print_json(data) if as_json else _show(out_dir / "refine.md")


@experiment_app.command(
    "regenerate",
    epilog=examples(
        "prism experiment regenerate --out docs/results --fresh-cache",
        "prism experiment regenerate --out /tmp/results --scenarios g1_conveyor --steps refine",
    ),
)
@friendly_errors
def regenerate_cmd(
    out_dir: Path = OUT,
    scenarios: str = typer.Option("g1_conveyor,g1_warehouse", "--scenarios", help="Comma list of scenarios."),
    steps: str = typer.Option(
        "vstop,refine,dr,stride,alpha,overconfidence,real", "--steps", help="Comma list of experiments."
    ),
    campaign_seeds: int = typer.Option(5, "--campaign-seeds", help="Independent campaigns of Table I."),
    iterations: int | None = typer.Option(
        None, "--iterations", help="Refinement iterations (default: scenario's)."
    ),
    compare_campaigns: int = typer.Option(
        2, "--compare-campaigns", help="Campaigns that also run margin, ensemble."
    ),
    fresh_cache: bool = typer.Option(
        False, "--fresh-cache", help="Start from an empty label cache in OUT/.cache."
    ),
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
) -> None:
    """Regenerate docs/results/ for both G1 scenarios (Tables I-V, figures, calibration), timing each step."""
    from prism_core.experiments.regenerate import STEPS, regenerate
    from prism_core.experiments.streams import MAX_CAMPAIGNS
    from prism_core.scenarios import get_scenario

    names = [s.strip() for s in scenarios.split(",") if s.strip()]
    for n in names:
        get_scenario(n)  # an unknown name fails here, listing the known ones
    todo = [s.strip() for s in steps.split(",") if s.strip()]
    bad = [s for s in todo if s not in STEPS]
    if bad:
        raise InputError(f"--steps takes {', '.join(STEPS)}; got {bad[0]!r}")
    if not 1 <= campaign_seeds <= MAX_CAMPAIGNS:
        raise InputError(f"--campaign-seeds must be between 1 and {MAX_CAMPAIGNS}, got {campaign_seeds}")
    where = out_dir / ".cache" if fresh_cache else _cache(cache)
    if fresh_cache and where.exists():
        raise InputError(f"--fresh-cache: {where} exists; remove it to start from an empty cache")
    with stage_progress() as p:
        rec = regenerate(
            out_dir,
            cache_dir=where,
            scenarios=names,
            campaign_seeds=campaign_seeds,
            iterations=iterations,
            compare_campaigns=compare_campaigns,
            steps=todo,
            nthread=nthread,
            progress=p,
        )
    print_json(rec)


@experiment_app.command("overconfidence")
@friendly_errors
def overconfidence_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    n_train: int | None = N_TRAIN,
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
) -> None:
    """Ensembles, weight decay and label smoothing against the default net: ECE before/after
    calibration, AUROC."""
    from prism_core.experiments.overconfidence import overconfidence

    cfg = _config(scenario, seed=seed)
    overconfidence(
        cfg, out_dir, cache_dir=_cache(cache), n_train=_n_train(scenario, n_train), nthread=nthread
    )
    _show(out_dir / "overconfidence.md")


@experiment_app.command("real")
@friendly_errors
def real_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    iterations: int | None = typer.Option(None, "--iterations", help="Refinement iterations K."),
    n0: int | None = typer.Option(None, "--n0", help="Initial trajectories."),
    n_i: int | None = typer.Option(None, "--n-i", help="New trajectories per iteration."),
    n_val: int | None = typer.Option(None, "--n-val", help="Validation logs."),
    n_test: int | None = typer.Option(None, "--n-test", help="Held-out test logs (paper: 5)."),
    mass: float = typer.Option(1.08, "--mass", help="Stand-in robot: factor on every mass and inertia."),
    damping: float = typer.Option(1.25, "--damping", help="Stand-in robot: joint damping factor."),
    friction: float = typer.Option(0.8, "--friction", help="Stand-in robot: friction factor."),
    noise: float = typer.Option(0.002, "--noise", help="Stand-in robot: encoder noise std (rad)."),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
    as_json: bool = typer.Option(False, "--json", help="Print the JSON result instead of the table."),
) -> None:
    """Table V: PRISM vs uniform on MCAP robot logs of a dynamics-shifted stand-in robot."""
    from prism_core.experiments.dynamics_shift import DynamicsShift
    from prism_core.experiments.real import real

    shift = DynamicsShift(mass=mass, damping=damping, friction=friction, joint_noise=noise)
    cfg = _config(scenario, iterations=iterations, n0=n0, n_i=n_i, n_val=n_val, n_test=n_test, seed=seed)
    with stage_progress() as p:
        data = real(cfg, out_dir, cache_dir=_cache(cache), shift=shift, nthread=nthread, progress=p)
    print_json(data) if as_json else _show(out_dir / "real.md")


def _n_train(scenario: str, n_train: int | None) -> int:
    from prism_core.scenarios import scenario_class

    return n_train or scenario_class(scenario).experiment_defaults.n_train


@experiment_app.command("dr")
@friendly_errors
def dr_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    n_train: int | None = N_TRAIN,
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
) -> None:
    """Table II: one monitor under single-factor DR perturbations (paper ranges)."""
    from prism_core.experiments.ablations import dr

    cfg = _config(scenario, seed=seed)
    with stage_progress() as p:
        dr(
            cfg,
            out_dir,
            cache_dir=_cache(cache),
            n_train=_n_train(scenario, n_train),
            nthread=nthread,
            progress=p,
        )
    _show(out_dir / "dr.md")


@experiment_app.command("stride")
@friendly_errors
def stride_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    n_train: int | None = N_TRAIN,
    strides: str | None = typer.Option(None, "--strides", help="Comma list; default: paper's 60..20 scaled."),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
) -> None:
    """Table III: class-balanced training at decreasing trigger strides."""
    from prism_core.experiments.ablations import stride

    try:
        given = tuple(int(s) for s in strides.split(",")) if strides else None
    except ValueError:
        raise InputError(f"--strides must be a comma list of integers, got {strides!r}") from None
    if given is not None and min(given) < 1:
        raise InputError("--strides must be >= 1")
    cfg = _config(scenario, seed=seed)
    with stage_progress() as p:
        stride(
            cfg,
            out_dir,
            cache_dir=_cache(cache),
            n_train=_n_train(scenario, n_train),
            strides=given,
            nthread=nthread,
            progress=p,
        )
    _show(out_dir / "stride.md")


@experiment_app.command("alpha")
@friendly_errors
def alpha_cmd(
    scenario: str = SCENARIO,
    out_dir: Path = OUT,
    n_train: int | None = N_TRAIN,
    train_stride: int | None = typer.Option(None, "--train-stride", help="Default: paper's 10, scaled."),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
) -> None:
    """Table IV: Safe / Unsafe accuracy for α from 0.47 to 0.57."""
    from prism_core.experiments.ablations import alpha

    cfg = _config(scenario, seed=seed)
    with stage_progress() as p:
        alpha(
            cfg,
            out_dir,
            cache_dir=_cache(cache),
            n_train=_n_train(scenario, n_train),
            train_stride=train_stride,
            nthread=nthread,
            progress=p,
        )
    _show(out_dir / "alpha.md")


def _labeled(
    scenario: str, seeds: str, stride: int, seed: int, cache: Path | None, nthread: int | None, p: Any
) -> tuple[LabelingSession, np.ndarray, np.ndarray, list[TrajectoryKey]]:
    """Features and labels of every stride-th state of the given nominal seeds (cached)."""
    from prism_core.engine.trajectory_key import TrajectoryKey
    from prism_core.experiments.common import LabelingSession

    if stride < 1:
        raise InputError(f"--stride must be >= 1, got {stride}")
    cfg = _config(scenario, seed=seed)
    sess = LabelingSession(cfg, _cache(cache), nthread, p)
    keys = [TrajectoryKey.sim(s) for s in parse_seeds(seeds)]
    sel = sess.uniform(keys, stride, "labels")
    # the groups come with the kept labels: an excluded one (a nominal_contact) has no row in x, y
    x, y, groups = sess.planner.xyg(sess.store, sel)
    return sess, x, y, list(groups)


def _seed_set(option: str, spec: str) -> set[int]:
    try:
        return set(parse_seeds(spec))
    except InputError as exc:
        raise InputError(f"{option}: {exc}") from None


def _disjoint(a_option: str, a: str, b_option: str, b: str) -> None:
    """Fitting and judging on the same trajectories would flatter the map: refuse shared seeds."""
    shared = _seed_set(a_option, a) & _seed_set(b_option, b)
    if shared:
        raise InputError(
            f"{a_option} and {b_option} share seed(s) {', '.join(map(str, sorted(shared)[:5]))}: "
            "they must be different trajectories"
        )


def _fit_map(
    mon: Monitor,
    scenario: str,
    seeds: str,
    stride: int,
    seed: int,
    cache: Path | None,
    nthread: int | None,
    p: Any,
) -> ValidationCalibration:
    """Label the validation seeds and store the map chosen on them in ``mon`` (returns the report)."""
    from prism_core.learning.calibrate_monitor import fit_calibration

    _, xv, yv, tv = _labeled(scenario, seeds, stride, seed, cache, nthread, p)
    return fit_calibration(mon, xv, yv, tv)


def _map_text(m: CalibrationMap) -> str:
    if m.kind == "temperature":
        return f"temperature (T = {m.temperature:.4g}, bias {m.bias:+.4g})"
    if m.kind == "isotonic":
        return f"isotonic ({len(m.knots_x)} knots)"
    return "identity"


def _print_fit(vc: ValidationCalibration) -> None:
    """The chosen map and the validation ECE before/after (on stderr: stdout may be JSON)."""
    console.print(
        f"calibration map: {_map_text(vc.choice.map)}, chosen on {vc.y.size} validation states of "
        f"{vc.n_trajectories} trajectories; validation ECE {vc.ece_raw:.4f} raw -> "
        f"{vc.ece_calibrated:.4f} calibrated ({vc.choice.n_folds}-fold cross-fitted by trajectory)"
    )


def _write_reliability(path: Path, vc: ValidationCalibration, alpha: float, title: str) -> Path:
    from prism_core.experiments.button import reliability_diagram

    bins_raw, bins_cal = vc.bins()
    fig = reliability_diagram(
        bins_raw, bins_cal, (vc.ece_raw, vc.ece_calibrated), alpha, title, judged_on="validation"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


@app.command(
    "train",
    epilog=examples(
        "prism train --scenario block_brake --seeds 100:115 --out monitor.pt --onnx monitor.onnx",
        "prism train --scenario block_brake --seeds 100:115 --val-seeds 300:310 --out monitor.pt "
        "--reliability monitor_reliability.png",
    ),
)
@friendly_errors
def train_cmd(
    scenario: str = SCENARIO,
    seeds: str = typer.Option("100:115", "--seeds", help="Nominal seeds to train on: 0:10, 3,5,8 or 7."),
    stride: int = typer.Option(3, "--stride", help="Label every stride-th state."),
    out_path: Path = typer.Option(..., "--out", help="Monitor file to write (.pt)."),
    onnx: Path | None = typer.Option(None, "--onnx", help="Also export ONNX here (checked against torch)."),
    balanced: bool = typer.Option(False, "--balanced", help="Subsample the majority class."),
    alpha: float = typer.Option(
        0.5,
        "--alpha",
        help="Decision threshold on the raw score; with a fitted map it is stored on the calibrated "
        "scale (map(α): the same decisions).",
    ),
    val_seeds: str | None = typer.Option(
        None,
        "--val-seeds",
        help="Validation seeds (not trained on) to fit the calibration map on; without them V̂ "
        "stays the raw score.",
    ),
    val_stride: int | None = typer.Option(None, "--val-stride", help="Validation stride (default --stride)."),
    reliability: Path | None = typer.Option(
        None, "--reliability", help="Write the validation reliability diagram here (PNG; needs --val-seeds)."
    ),
    label_smoothing: float = typer.Option(
        0.0, "--label-smoothing", help="Label smoothing ε: targets y (1 - ε) + ε/2 (0 = hard labels)."
    ),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Label nominal seeds uniformly, train a monitor on them and fit its calibration map on
    validation seeds."""
    from prism_core.learning.monitor import train_monitor
    from prism_core.learning.monitor_config import MonitorConfig, monitor_args
    from prism_core.learning.sampling import class_balanced

    if reliability is not None and val_seeds is None:
        raise InputError("--reliability needs --val-seeds: the diagram is drawn on validation states")
    if val_seeds is not None:
        _disjoint("--seeds", seeds, "--val-seeds", val_seeds)
    config = MonitorConfig(seed=seed, label_smoothing=label_smoothing)  # a bad ε fails before labeling
    with stage_progress() as p:
        sess, x, y, _ = _labeled(scenario, seeds, stride, seed, cache, nthread, p)
    if balanced:
        pick = class_balanced(y, seed)
        x, y = x[pick], y[pick]
    mon = train_monitor(x, y, **monitor_args(sess.scenario, config, alpha))
    summary: dict[str, Any] = {
        "monitor": str(out_path),
        "n_train": int(y.size),
        "n_unsafe": int((~y).sum()),
        # per member: the losses per epoch (also in the monitor file's metrics["curves"])
        "training": finite_or_none(member_curves(mon.metrics)),
    }
    if val_seeds is None:
        console.print(
            "no validation seeds (--val-seeds): the calibration map stays identity, V̂ is the raw score"
        )
        summary["calibration"] = mon.calibration.to_dict()
    else:
        with stage_progress() as p:
            vc = _fit_map(mon, scenario, val_seeds, val_stride or stride, seed, cache, nthread, p)
        mon.alpha = float(mon.calibration.apply(np.array([alpha]))[0])
        mon.metrics["reliability"] = vc.to_dict()
        _print_fit(vc)
        console.print(f"α = {alpha:g} on the raw scale is α = {mon.alpha:.4f} on the calibrated scale")
        summary["calibration"] = vc.to_dict() | {"alpha_raw": alpha, "alpha_calibrated": mon.alpha}
        if reliability is not None:
            title = f"Reliability on validation seeds {val_seeds} — {scenario}"
            summary["reliability_png"] = str(_write_reliability(reliability, vc, mon.alpha, title))
    mon.save(out_path)
    if onnx is not None:
        from prism_core.deploy.features_graph import check_features_onnx, export_features_onnx

        export_features_onnx(mon, onnx)
        diff = check_features_onnx(mon, onnx, x[: min(len(x), 4096)])
        summary |= {"onnx": str(onnx), "onnx_max_abs_diff": diff}
    if as_json:
        print_json(summary)
        return
    _print_trained(summary, scenario)


def _print_trained(s: dict[str, Any], scenario: str) -> None:
    """What `prism train` wrote, in words, and the commands that come next."""
    cal = s["calibration"]
    scale = "calibrated" if "alpha_calibrated" in cal else "raw (no --val-seeds: no calibration map)"
    say(
        f"wrote {s['monitor']}: trained on {s['n_train']} labeled states, {s['n_unsafe']} unsafe; "
        f"V̂ is {scale}",
    )
    for line in curve_lines(s["training"]):
        say(f"  {line}")
    if "onnx" in s:
        say(f"wrote {s['onnx']} (largest difference from torch {s['onnx_max_abs_diff']:.2e})")
    if "reliability_png" in s:
        say(f"wrote {s['reliability_png']} (validation reliability diagram)")
    say("next:")
    for cmd, why in (
        (
            f"prism calibrate {s['monitor']} --scenario {scenario} "
            "--epsilon 0.2 --delta 0.1 --out certified.pt",
            "certify α",
        ),
        (f"prism export {s['monitor']} --out deploy/monitor.onnx", "the robot's graph"),
    ):
        say(f"  {cmd}   # {why}")


@app.command(
    "calibrate",
    epilog=examples(
        # 19 of these 60 trajectories hold an unsafe state: enough for ε = 0.2 at δ = 0.1 (the
        # bound counts trajectories; ε = δ = 0.05 needs 59 of them)
        "prism calibrate monitor.pt --scenario block_brake --seeds 500:560 --epsilon 0.2 --delta 0.1",
    ),
)
@friendly_errors
def calibrate_cmd(
    monitor: Path = typer.Argument(..., help="Monitor file (.pt) from `prism train` or a campaign."),
    scenario: str = SCENARIO,
    seeds: str = typer.Option(
        "500:560", "--seeds", help="Calibration seeds, never trained on (>= 59 for ε = δ = 0.05)."
    ),
    stride: int = typer.Option(1, "--stride"),
    epsilon: float = typer.Option(0.05, "--epsilon", help="Allowed false-safe rate."),
    delta: float = typer.Option(0.05, "--delta", help="1 - confidence of the bound."),
    unit: str = typer.Option(
        "trajectory", "--unit", help="trajectory: trajectories i.i.d. (sound); state: states i.i.d."
    ),
    guarantee: str = typer.Option(
        "mean",
        "--guarantee",
        help="trajectory unit: mean = expected per-trajectory false-safe fraction, "
        "any = P(a trajectory has a false-safe state).",
    ),
    out_path: Path | None = typer.Option(None, "--out", help="Write the monitor with the certified α here."),
    map_seeds: str | None = typer.Option(
        None,
        "--map-seeds",
        help="(Re)fit the calibration map on these seeds (not --seeds) before certifying α on the "
        "calibrated scale.",
    ),
    reliability: Path | None = typer.Option(
        None, "--reliability", help="Write the refit's reliability diagram here (PNG; needs --map-seeds)."
    ),
    seed: int = SEED,
    cache: Path | None = CACHE,
    nthread: int | None = NTHREAD,
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Choose α so the false-safe rate is <= ε with confidence 1 - δ; report bound and Safe accuracy.

    α is certified on the monitor's calibrated V̂ (the raw score if it has no map); --map-seeds
    first (re)fits the map on other seeds, so that α reads as a P(safe stop | x) level."""
    from prism_core.learning.calibration import calibrate
    from prism_core.learning.monitor import Monitor

    mon = Monitor.load(monitor)
    if mon.scenario != scenario:
        raise InputError(f"monitor is for scenario '{mon.scenario}', not '{scenario}'")
    from prism_core.scenarios import get_scenario

    version = get_scenario(scenario).version  # checked before labeling: a stale monitor wastes no rollouts
    if mon.scenario_version != version:
        raise InputError(
            f"monitor was trained on {scenario} version {mon.scenario_version}, "
            f"the scenario is now version {version}"
        )
    if unit not in ("state", "trajectory"):
        raise InputError(f"--unit must be 'state' or 'trajectory', got {unit!r}")
    if reliability is not None and map_seeds is None:
        raise InputError("--reliability needs --map-seeds: the diagram is drawn on the refit's states")
    vc = None
    if map_seeds is not None:
        # the map must not see the certification states: α's bound assumes scores fixed in advance
        _disjoint("--map-seeds", map_seeds, "--seeds", seeds)
        with stage_progress() as p:
            vc = _fit_map(mon, scenario, map_seeds, stride, seed, cache, nthread, p)
        _print_fit(vc)
    elif mon.calibration.is_identity:
        console.print(
            "the monitor has no calibration map: α is certified on the raw score "
            "(fit one with --map-seeds, or `prism train --val-seeds`)"
        )
    with stage_progress() as p:
        _, x, y, traj = _labeled(scenario, seeds, stride, seed, cache, nthread, p)
    # calibrate() names a bad --guarantee; Literal types cannot be typer options here
    cal = calibrate(mon.predict(x), y, epsilon, delta, traj, unit, guarantee)  # type: ignore[arg-type]
    n_traj = len(set(traj))
    if unit == "state" and n_traj < MIN_CALIBRATION_TRAJECTORIES:
        console.print(
            f"[yellow]warning:[/] only {n_traj} calibration trajectories; states within one are "
            "correlated, so the bound is optimistic — use at least "
            f"{MIN_CALIBRATION_TRAJECTORIES}"
        )
    scale = "raw" if mon.calibration.is_identity else "calibrated"
    if vc is not None:
        mon.metrics["reliability"] = vc.to_dict()
        if reliability is not None:
            title = f"Reliability on map seeds {map_seeds} — {scenario}"
            _write_reliability(reliability, vc, cal.alpha, title)
    if out_path is not None:
        mon.alpha = cal.alpha
        mon.metrics["calibration"] = cal.to_dict()
        mon.save(out_path)
    if as_json:
        print_json(cal.to_dict() | {"scale": scale, "calibration_map": mon.calibration.to_dict()})
        return
    say(
        f"certified α = {cal.alpha:.6f} on the {scale} scale ({_map_text(mon.calibration)} map): "
        f"{cal.statement}, with confidence {1 - delta:.0%}"
    )
    allowed = "" if cal.allowed_false_safe is None else f" (allowed {cal.allowed_false_safe})"
    say(
        f"  calibration: {cal.n_unsafe} unsafe / {cal.n_safe} safe states in {n_traj} trajectories; "
        f"the bound counts {cal.n_units} {'states' if cal.unit == 'state' else 'trajectories'}{allowed}; "
        f"{cal.false_safe_on_calibration} unsafe states scored >= α; "
        f"certified quantity {cal.calibration_risk:.4f} on calibration, "
        f"1-δ upper bound {cal.false_safe_bound:.4f}"
    )
    say(
        f"  Safe accuracy at α: {cal.safe_acc:.3f} (95% CI {cal.safe_acc_ci[0]:.3f}-{cal.safe_acc_ci[1]:.3f})"
    )
