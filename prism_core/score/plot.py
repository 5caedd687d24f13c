"""The PNG of a scored log: V̂ over time with α, the phases shaded, the decision as a strip."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from prism_core.score.run import ScoredLog


def plot_scored(s: ScoredLog, path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, strip) = plt.subplots(
        2, 1, figsize=(10, 4.2), sharex=True, gridspec_kw={"height_ratios": [6, 1]}, constrained_layout=True
    )
    t = s.time_s
    names = list(dict.fromkeys(s.phase))
    colors = plt.get_cmap("tab10")
    phase = np.asarray(s.phase)
    starts = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    ends = np.r_[starts[1:], len(t)]
    seen: set[str] = set()
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    for a, b in zip(starts, ends, strict=True):
        name = str(phase[a])
        ax.axvspan(
            t[a],
            t[b - 1] + dt,
            color=colors(names.index(name) % 10),
            alpha=0.15,
            lw=0,
            label=None if name in seen else name,
        )
        seen.add(name)
    ax.plot(t, s.v_hat, color="black", lw=1.2, label="V̂")
    ax.axhline(s.alpha, color="crimson", ls="--", lw=1, label=f"α = {s.alpha:.3g}")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("V̂ = P(safe stop)")
    fig.suptitle(title or "PRISM stoppability along the log")
    # above the plot: V̂ spans the whole height, a legend inside would cover it
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize=8, ncol=min(len(names) + 2, 8),
              frameon=False)  # fmt: skip
    strip.imshow(
        s.stoppable[None, :].astype(float),
        aspect="auto",
        cmap="RdYlGn",
        vmin=0,
        vmax=1,
        extent=(t[0], t[-1] + dt, 0, 1),
        interpolation="nearest",
    )
    strip.set_yticks([])
    strip.set_ylabel("stop ok", rotation=0, ha="right", va="center", fontsize=8)
    strip.set_xlabel("time since the first sample (s)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path
