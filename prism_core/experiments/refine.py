"""Table I: PRISM iterations against full-buffer uniform training at matched volume and exposure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prism_core.baselines import matched_volume_trajectories, uniform_baseline
from prism_core.campaign import CampaignConfig, IterationResult
from prism_core.campaign_run import drive
from prism_core.experiments.common import (
    TABLE_I_HEADER,
    Session,
    baseline_dict,
    baseline_row,
    iteration_row,
    markdown_table,
    nan_if_none,
    write_report,
)
from prism_core.experiments.figures import most_unsafe, safety_score_figure, spatial_map_figure
from prism_core.metrics import pct


def run_prism(session: Session) -> list[IterationResult]:
    done = drive(session.planner, session.store, session.executor, progress=session.progress)
    assert done is not None
    return done.rows


def refine(
    config: CampaignConfig,
    out: Path,
    *,
    cache_dir: Path,
    acquisitions: tuple[str, ...] = ("loss",),
    nthread: int | None = None,
    progress: Any = None,
    session: Session | None = None,
) -> dict[str, Any]:
    """Run PRISM (and optional label-free variants) and both baselines; write refine.{json,md,png}.

    ``session`` replaces the default in-memory store + cached local executor (the embedded demo
    passes its SQL store and worker processes).
    """
    main = session or Session(config, cache_dir, nthread, progress)
    rows = run_prism(main)
    final = rows[-1]
    variants: dict[str, list[IterationResult]] = {}
    for acq in acquisitions:
        if acq == config.acquisition:
            continue
        d = config.to_dict() | {"acquisition": acq}
        if acq == "ensemble":  # disagreement needs several members
            d["monitor"] = d["monitor"] | {"members": max(3, config.monitor.members)}
        variants[acq] = run_prism(main.with_config(CampaignConfig.from_dict(d)))
    n_vol = matched_volume_trajectories(
        main.planner, main.store, main.executor, final.n_labels, config.init_stride
    )
    n_exp = final.n_trajectories
    base_vol = uniform_baseline(
        main.planner, main.store, main.executor, n_vol, config.init_stride, f"{n_vol} Traj."
    )
    base_exp = uniform_baseline(
        main.planner, main.store, main.executor, n_exp, config.init_stride, f"{n_exp} Traj."
    )
    # headline: first PRISM iteration whose Unsafe accuracy reaches the matched-exposure baseline's
    match = next(
        (r for r in rows if r.unsafe_acc is not None and r.unsafe_acc >= base_exp.metrics.unsafe_acc), None
    )
    lo = base_exp.metrics.unsafe_acc_ci[0]  # statistically indistinguishable from the baseline
    close = next((r for r in rows if r.unsafe_acc is not None and r.unsafe_acc >= lo), None)
    headline = {
        "baseline_unsafe_acc_ci": list(base_exp.metrics.unsafe_acc_ci),
        "prism_labels_within_ci": None if close is None else close.n_labels,
        "fraction_within_ci": None if close is None else close.n_labels / base_exp.n_labels,
        "baseline": base_exp.name,
        "baseline_unsafe_acc": base_exp.metrics.unsafe_acc,
        "baseline_labels": base_exp.n_labels,
        "prism_iteration": None if match is None else match.iteration,
        "prism_labels": None if match is None else match.n_labels,
        "fraction_of_baseline_labels": None if match is None else match.n_labels / base_exp.n_labels,
        "final_prism_labels_fraction": final.n_labels / base_exp.n_labels,
    }
    table = []
    for name, rs in [(f"PRISM ({config.acquisition})", rows)] + [
        (f"PRISM ({a})", v) for a, v in variants.items()
    ]:
        for r in rs:
            table.append(iteration_row(name, r))
    for b in _distinct(base_vol, base_exp):
        table.append(baseline_row(b))
    n_test = final.n_test
    md = (
        f"# Table I — progressive refinement ({config.scenario})\n\n"
        f"Held-out test set: {config.n_test} trajectories never trained on, every {config.test_stride}th "
        f"state ({n_test} labels). α = {config.alpha}. PRISM: N0 = {config.n0}, N_I = {config.n_i}, "
        f"init stride {config.init_stride}, coarse {config.coarse_stride}, fine {config.fine_stride}, "
        f"window ±{config.window}, δ = {config.delta}, β = {config.beta}. Baselines: uniform stride "
        f"{config.init_stride} on the first trajectories of the same stream.\n\n"
        + markdown_table(TABLE_I_HEADER, table)
        + _headline_md(headline)
    )
    fig = _curve_figure(rows, variants, _distinct(base_vol, base_exp), config)
    figures = {"refine_curve": fig}
    mon = main.store.get_monitor(final.iteration)
    assert mon is not None  # drive stored it with its row
    test_keys = config.roles().test
    if test_keys:
        figures["fig3_safety_score"] = safety_score_figure(main, mon, most_unsafe(main, test_keys))
        figures["fig4_spatial_map"] = spatial_map_figure(main, mon, test_keys)
    data = {
        "config": config.to_dict(),
        "prism": [r.model_dump(mode="json") for r in rows],
        "variants": {a: [r.model_dump(mode="json") for r in v] for a, v in variants.items()},
        "baselines": [baseline_dict(b) for b in (base_vol, base_exp)],
        "headline": headline,
        "labels_computed": main.executor.computed_labels,
    }
    out = Path(out)
    mon.save(out / "refine_monitor.pt")
    data["files"] = [str(p) for p in write_report(out, "refine", data, md, figures)]
    return data


def _distinct(vol: Any, exp: Any) -> list[Any]:
    """Both baselines, or one when matched volume and exposure need the same trajectories."""
    return [exp] if vol.n_trajectories == exp.n_trajectories else [vol, exp]


def _headline_md(h: dict[str, Any]) -> str:
    return _headline_exact(h) + _headline_ci(h)


def _headline_ci(h: dict[str, Any]) -> str:
    lo, hi = h["baseline_unsafe_acc_ci"]
    if h["prism_labels_within_ci"] is None:
        return f"PRISM never entered the baseline's 95% interval [{pct(lo)}, {pct(hi)}]%.\n"
    return (
        f"PRISM is first inside the baseline's 95% interval [{pct(lo)}, {pct(hi)}]% with "
        f"{h['prism_labels_within_ci']} labels = {100 * h['fraction_within_ci']:.0f}% of the baseline's.\n"
    )


def _headline_exact(h: dict[str, Any]) -> str:
    if h["prism_labels"] is None:
        return (
            f"\n**Headline:** PRISM did not reach the {h['baseline']} baseline's Unsafe accuracy "
            f"({pct(h['baseline_unsafe_acc'])}%) within the run; its final buffer is "
            f"{100 * h['final_prism_labels_fraction']:.0f}% of the baseline's labels.\n"
        )
    return (
        f"\n**Headline:** PRISM matches the {h['baseline']} baseline's Unsafe accuracy "
        f"({pct(h['baseline_unsafe_acc'])}%) at iteration {h['prism_iteration']} with "
        f"{h['prism_labels']} labels = {100 * h['fraction_of_baseline_labels']:.0f}% of the baseline's "
        f"{h['baseline_labels']}.\n"
    )


def _curve_figure(rows, variants, baselines, config):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for name, rs in [(config.acquisition, rows), *variants.items()]:
        n = [r.n_labels for r in rs]
        ax[0].plot(n, [nan_if_none(r.unsafe_acc) for r in rs], "o-", label=f"PRISM ({name})", ms=3)
        ax[1].plot(n, [nan_if_none(r.safe_acc) for r in rs], "o-", label=f"PRISM ({name})", ms=3)
    for b, mk in zip(baselines, ("s", "D"), strict=False):
        ax[0].plot([b.n_labels], [b.metrics.unsafe_acc], mk, ms=8, label=f"uniform {b.name}")
        ax[1].plot([b.n_labels], [b.metrics.safe_acc], mk, ms=8, label=f"uniform {b.name}")
    for a, t in zip(ax, ("Unsafe accuracy (test)", "Safe accuracy (test)"), strict=True):
        a.set_xlabel("labels in the training buffer")
        a.set_ylabel(t)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[0].set_ylim(-0.02, 1.02)
    fig.suptitle(f"PRISM vs uniform — {config.scenario}")
    return fig
