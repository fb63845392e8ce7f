"""Plots of the analytical model's checks."""

from __future__ import annotations

import matplotlib.pyplot as plt

from cellwet.outputs import save_figure


def plot_check(df, path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for i, (case, g) in enumerate(df.groupby("case", sort=False)):
        c = plt.cm.tab10(i)
        axes[0].plot(g.height_um, 60 * g.v_2d_um_per_s, "o", color=c, label=f"2D solver, {case}")
        axes[0].plot(g.height_um, 60 * g.v_theory_um_per_s, "-", color=c, label=f"Eq. 5, {case}")
        axes[1].plot(g.height_um, g.ratio_2d_over_theory, "o-", color=c, label=case)
    axes[0].set_xlabel("rectangle height H (um)")
    axes[0].set_ylabel("speed (um/min)")
    axes[0].legend(fontsize=7)
    axes[1].axhline(1, color="grey", lw=0.8)
    axes[1].set_xlabel("rectangle height H (um)")
    axes[1].set_ylabel("v 2D / v theory")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
