"""Pictures of the simulator benchmarks (:mod:`cellwet.bench.simulator`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet.outputs import save_figure


def plot_pareto(df: pd.DataFrame, path: Path) -> None:
    scenes = list(dict.fromkeys(df.scene))
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.5 * len(scenes), 5), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        d = df[(df.scene == scene) & (df.error == "") & (df.case != "reference")]
        floor = 1e-5
        for grp, mk in (("preset", "s"), ("reference", "D"), ("variant", "o")):
            g = d[d.group == grp]
            ax.scatter(g.wall_s_per_sim_s, np.maximum(g.error_max, floor), marker=mk, label=grp)
            for _, r in g.iterrows():
                ax.annotate(r.case, (r.wall_s_per_sim_s, max(r.error_max, floor)), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
        pts = d.sort_values("wall_s_per_sim_s")
        front, best = [], np.inf
        for _, r in pts.iterrows():
            if r.error_max < best:
                best = r.error_max
                front.append((r.wall_s_per_sim_s, max(r.error_max, floor)))
        if front:
            ax.plot(*zip(*front), "k--", lw=0.8, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(0.01, color="g", lw=0.6, ls=":")
        ax.axhline(0.05, color="orange", lw=0.6, ls=":")
        ax.set_xlabel("wall time per simulated second (s/s)")
        ax.set_ylabel(r"max relative error of speed and $H_\mathrm{eff}$ vs reference")
        ax.set_title(f"{scene}: error vs cost")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_placement(df: pd.DataFrame, path: Path) -> None:
    """Steady speed and H_eff against the face's offset within a grid row, one line per preset."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, q, label in zip(axes, ("speed_um_per_s", "effective_height_um"),
                            ("steady speed (µm/s)", r"$H_\mathrm{eff}$ (µm)")):
        for p, d in df.groupby("preset", sort=False):
            ax.plot(d.offset_rows, d[q], "o-", label=p)
            ax.plot(d.offset_rows[~d.steady], d[q][~d.steady], "kx", ms=9)
        ax.set_xlabel("substrate face offset (fraction of a grid row)")
        ax.set_ylabel(label)
    axes[0].legend(title="preset (x: not steady)")
    fig.suptitle("Where the substrate face falls between grid rows")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def plot_steady_pareto(sm: pd.DataFrame, path: Path) -> None:
    """|steady speed error| and |H_eff error| against the reference, vs wall time per run."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    d = sm.iloc[:-1]  # the reference itself has no error
    d = d[np.isfinite(d.mean_wall_s) & (d.mean_wall_s > 0)]
    for q, mk in (("speed_um_per_s", "o"), ("effective_height_um", "s")):
        err = 100 * d[f"{q}_mean_vs_finest_mean"].abs()
        name = {"speed_um_per_s": "speed", "effective_height_um": r"$H_\mathrm{eff}$"}[q]
        ax.scatter(d.mean_wall_s, err.clip(lower=1e-3), marker=mk, label=name)
    for _, r in d.iterrows():
        ax.annotate(r.preset, (r.mean_wall_s, max(100 * abs(r.speed_um_per_s_mean_vs_finest_mean), 1e-3)),
                    fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    if len(d):
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel("wall time per steady run (s)")
    ax.set_ylabel(f"|error| vs {sm.preset.iloc[-1]} (%)")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
