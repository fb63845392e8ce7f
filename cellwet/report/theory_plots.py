"""Plots of the analytical model's checks."""

from __future__ import annotations

import matplotlib.pyplot as plt

from cellwet.outputs import save_figure


def plot_check(df, path) -> None:
    from cellwet.report.style import TWO_COLUMN_IN, UM, UM_PER_MIN, paper_style

    with paper_style():
        _plot_check(df, path, TWO_COLUMN_IN, UM, UM_PER_MIN)


def _plot_check(df, path, width, UM, UM_PER_MIN) -> None:  # noqa: N803
    fig, axes = plt.subplots(1, 2, figsize=(width, 2.8))
    for i, (case, g) in enumerate(df.groupby("case", sort=False)):
        c = plt.cm.tab10(i)
        axes[0].plot(g.height_um, 60 * g.v_2d_um_per_s, "o", color=c, label=f"2D solver, {case}")
        axes[0].plot(g.height_um, 60 * g.v_theory_um_per_s, "-", color=c, label=f"Eq. 5, {case}")
        axes[1].plot(g.height_um, g.ratio_2d_over_theory, "o-", color=c, label=case)
    axes[0].set_xlabel(f"rectangle height $H$ ({UM})")
    axes[0].set_ylabel(f"speed ({UM_PER_MIN})")
    axes[0].legend(fontsize=7)
    axes[1].axhline(1, color="grey", lw=0.8)
    axes[1].set_xlabel(f"rectangle height $H$ ({UM})")
    axes[1].set_ylabel(r"$v_\mathrm{2D}$ / $v_\mathrm{theory}$")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=300)
    plt.close(fig)
