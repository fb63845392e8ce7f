"""Plots of the chamber's branches (``cellwet branches``): speed, H_eff and the contact ratio against
the chamber height, solid where the state is stable and dashed where it is not; the unstable modes."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cellwet.outputs import save_figure

_QUANTITIES = (("speed_um_per_s", "speed ({UM_PER_MIN})", 60.0),
               ("effective_height_um", "$H_\\mathrm{{eff}}$ ({UM})", 1.0),
               ("contact_ratio_shorter_over_longer", "shorter / longer contact", 1.0))


def _runs(stable: np.ndarray):
    """Index ranges of equal stability, each sharing its end point with the next (a continuous line)."""
    start = 0
    for i in range(1, len(stable) + 1):
        if i == len(stable) or stable[i] != stable[start]:
            yield slice(start, min(i + 1, len(stable))), bool(stable[start])
            start = i


def plot_branches(df, path, *, bifurcations=None) -> None:
    """The branches (``branches.csv``'s rows) against h; each located bifurcation (``bifurcations.csv``'s
    rows) as a vertical dotted line in its reading's colour, its bracket shaded."""
    from cellwet.report.style import TWO_COLUMN_IN, UM, UM_PER_MIN, paper_style

    with paper_style():
        fig, axes = plt.subplots(1, 3, figsize=(TWO_COLUMN_IN, 2.6))
        df = df.assign(contact_ratio_shorter_over_longer=np.minimum(df.contact_ratio_bottom_over_top,
                                                                    1.0 / df.contact_ratio_bottom_over_top))
        for i, ((reading, branch), g) in enumerate(df.groupby(["reading", "branch"], sort=False)):
            g = g.sort_values("h_um")
            colour = plt.cm.tab10(sorted(df.reading.unique()).index(reading))
            marker = "o" if branch == "symmetric" else "s"
            for ax, (col, label, scale) in zip(axes, _QUANTITIES):
                y = g[col].to_numpy(dtype=float) * scale
                h = g.h_um.to_numpy(dtype=float)
                for sl, stable in _runs(g.stable.to_numpy(dtype=bool)):
                    ax.plot(h[sl], y[sl], "-" if stable else "--", color=colour, lw=1.2)
                ax.plot(h, y, marker, color=colour, ms=2.5, mfc="white" if branch == "lopsided" else colour,
                        label=f"{reading}, {branch}")
                bad = (g.verified == False).to_numpy()  # noqa: E712  (None: not checkable)
                if bad.any():
                    ax.plot(h[bad], y[bad], "x", color="black", ms=5, label=None)
                ax.set_xlabel(f"chamber height $h$ ({UM})")
                ax.set_ylabel(label.format(UM=UM, UM_PER_MIN=UM_PER_MIN))
        readings = sorted(df.reading.unique())
        for b in ([] if bifurcations is None else bifurcations.itertuples()):
            if b.reading not in readings:
                continue
            colour = plt.cm.tab10(readings.index(b.reading))
            for ax in axes:
                ax.axvspan(b.h_low_um, b.h_high_um, color=colour, alpha=0.12, lw=0)
                ax.axvline(b.h_um, color=colour, ls=":", lw=0.9)
            # above the panel, clear of the data
            axes[0].annotate(str(b.kind).replace("hopf", "Hopf"), (b.h_um, 1.02), xycoords=("data", "axes fraction"),
                             fontsize=7, va="bottom", ha="center", color=colour, annotation_clip=False)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper center", ncol=4, fontsize=7, frameon=False,
                   title="solid: stable, dashed: unstable, x: the verdict not seen on the map", title_fontsize=7)
        fig.tight_layout(rect=(0, 0, 1, 0.84))
        save_figure(fig, path, dpi=300)
        plt.close(fig)


def plot_modes(modes: dict, path) -> None:
    """Each mode (phi's perturbation on the grid, rows bottom to top) as an image, odd about the mid-plane."""
    from cellwet.report.style import TWO_COLUMN_IN, UM, paper_style

    with paper_style():
        fig, axes = plt.subplots(len(modes), 1, figsize=(TWO_COLUMN_IN, 1.8 * len(modes)), squeeze=False)
        for ax, (name, m) in zip(axes[:, 0], modes.items()):
            lim = float(np.abs(m).max()) or 1.0
            ax.imshow(m, origin="lower", cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
            head, _, h = name.rpartition("_h")
            ax.set_title(f"leading odd mode: {head.replace('_', ', ')}, h = {h} {UM}", fontsize=8)
            ax.set_xlabel("grid column (co-moving frame)")
            ax.set_ylabel("grid row")
        fig.tight_layout()
        save_figure(fig, path, dpi=200)
        plt.close(fig)
