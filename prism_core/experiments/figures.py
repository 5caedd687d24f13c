"""Fig. 3 (safety score along one trajectory) and Fig. 4 ((x, y) map of labels and predictions)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.learning.monitor import Monitor


def _listed_colours(name: str) -> Sequence[Any]:
    cmap = plt.get_cmap(name)
    assert isinstance(cmap, ListedColormap)  # the qualitative maps are lists of colours
    return cast(Sequence[Any], cmap.colors)  # typed as any array-like; these are tuples of RGB tuples


_PHASE_COLOURS = _listed_colours("Pastel1")


def plane_coordinates(
    scenario: Any, physics: np.ndarray, features: np.ndarray
) -> tuple[np.ndarray, np.ndarray, str, str]:
    """Where a state is in the plane: the free base (x, y) of a floating robot, else 2 features."""
    model = scenario.model()
    if model.njnt and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE:
        from prism_core.engine.state_layout import state_slices

        q = state_slices(model, scenario.state_spec)["qpos"]
        return physics[:, q.start], physics[:, q.start + 1], "base x (m)", "base y (m)"
    names = scenario.feature_names()
    return features[:, 0], features[:, 1], names[0], names[1]


def _test_labels(session: Any, key: TrajectoryKey) -> tuple[np.ndarray, np.ndarray]:
    reqs = [r for r in session.test_requests() if r.trajectory == key]
    labels = session.store.get_labels(reqs)
    idx = np.array([r.state_index for r in reqs], dtype=np.int64)
    safe = np.array([labels[r].safe for r in reqs], dtype=bool)
    return idx, safe


def most_unsafe(session: Any, keys: Sequence[TrajectoryKey]) -> TrajectoryKey:
    """The test trajectory with the most unsafe labels (the interesting one to plot)."""
    return max(keys, key=lambda k: (int((~_test_labels(session, k)[1]).sum()), k))


def safety_score_figure(session: Any, monitor: Monitor, key: TrajectoryKey) -> Figure:
    """V̂ over one full trajectory, phases shaded, true labels of the test states marked."""
    traj = session.trajectory(key)
    feats = session.planner.features(session.store, key)
    v = monitor.predict(feats)
    t = traj.time - traj.time[0]
    fig, ax = plt.subplots(figsize=(10, 3.2))
    start = 0
    for i in range(1, len(traj) + 1):  # shade each run of one phase
        if i == len(traj) or traj.phase[i] != traj.phase[start]:
            ph = int(traj.phase[start])
            ax.axvspan(
                t[start],
                t[min(i, len(t) - 1)],
                color=_PHASE_COLOURS[ph % len(_PHASE_COLOURS)],
                alpha=0.6,
                lw=0,
                label=traj.phase_names[ph],
            )
            start = i
    ax.plot(t, v, color="k", lw=1, label="V̂ (monitor)")
    ax.axhline(monitor.alpha, color="gray", ls="--", lw=1, label=f"α = {monitor.alpha:g}")
    idx, safe = _test_labels(session, key)
    if idx.size:
        ax.scatter(t[idx[safe]], np.full(safe.sum(), 1.03), s=8, c="tab:blue", marker="|", label="true safe")
        ax.scatter(
            t[idx[~safe]], np.full((~safe).sum(), -0.03), s=8, c="tab:red", marker="|", label="true unsafe"
        )
    handles, names = ax.get_legend_handles_labels()
    uniq = dict(zip(names, handles, strict=True))
    ax.legend(uniq.values(), uniq.keys(), fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    ax.set_ylim(-0.08, 1.08)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("V̂ (raw score; calibrated: see reliability)")
    ax.set_title(f"Safety score along {key} ({traj.scenario})")
    return fig


def spatial_map_figure(
    session: Any, monitor: Monitor, keys: Sequence[TrajectoryKey], bins: int = 40
) -> Figure:
    """Left: labeled test states at their (x, y), by true label. Right: binned mean V̂, α contour."""
    sc = session.scenario
    phys, feats = [], []
    for k in keys:
        phys.append(session.trajectory(k).physics)
        feats.append(session.planner.features(session.store, k))
    phys_a, feats_a = np.concatenate(phys), np.concatenate(feats)
    x, y, xl, yl = plane_coordinates(sc, phys_a, feats_a)
    v = monitor.predict(feats_a)
    reqs = session.test_requests()
    labels = session.store.get_labels(reqs)
    lx, ly, lab = [], [], []
    for r in reqs:
        if r.trajectory in keys:
            tr = session.trajectory(r.trajectory)
            f = session.planner.features(session.store, r.trajectory)[r.state_index : r.state_index + 1]
            px, py, _, _ = plane_coordinates(sc, tr.physics[r.state_index : r.state_index + 1], f)
            lx.append(px[0])
            ly.append(py[0])
            lab.append(labels[r].safe)
    lab_a = np.array(lab, dtype=bool)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2), sharex=True, sharey=True)
    lx_a, ly_a = np.array(lx), np.array(ly)
    ax[0].scatter(lx_a[lab_a], ly_a[lab_a], s=4, c="tab:blue", label="safe", alpha=0.6)
    ax[0].scatter(lx_a[~lab_a], ly_a[~lab_a], s=6, c="tab:red", label="unsafe", alpha=0.8)
    ax[0].legend(fontsize=7)
    ax[0].set_title("test states by true label")
    h_sum, xe, ye = np.histogram2d(x, y, bins=bins, weights=v)
    h_n, _, _ = np.histogram2d(x, y, bins=[xe, ye])
    mean = np.where(h_n > 0, h_sum / np.maximum(h_n, 1), np.nan)
    xc, yc = (xe[:-1] + xe[1:]) / 2, (ye[:-1] + ye[1:]) / 2
    masked = np.ma.masked_invalid(mean.T)
    cs = ax[1].contourf(xc, yc, masked, levels=np.linspace(0, 1, 11), cmap="RdBu")
    if np.nanmin(mean) < monitor.alpha < np.nanmax(mean):
        ax[1].contour(xc, yc, masked, levels=[monitor.alpha], colors="k", linewidths=1)
    fig.colorbar(cs, ax=ax[1], label="mean V̂ (red: predicted unsafe)")
    ax[1].set_title(f"monitor: mean V̂ per cell, α = {monitor.alpha:g} contour")
    for a in ax:
        a.set_xlabel(xl)
    ax[0].set_ylabel(yl)
    fig.suptitle(f"Spatial map ({sc.name}, {len(keys)} test trajectories)")
    return fig
