"""The experiment report: tables and the figures a reader would look at.

Figures: V_x vs chamber height per coating with SEM (paper Fig. 4b), a SuperPlot (cells coloured
by day, day means on top; Lord et al. 2020), the contact-area ratio per condition (Fig. 4d),
speed vs gradient steepness (Fig. S11), and a quality-control overlay of the filtered tracks.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet.analysis.io import open_stack
from cellwet.outputs import atomic_write_text, markdown_cell, save_figure

GRADIENT_C0_NM = 100.0  # cAMP at the source channel (paper): gradient = C0 / chamber length


def plot_speed_vs_height(conditions: pd.DataFrame, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 4))
    for coat, g in conditions.groupby("bottom_coating"):
        g = g.groupby("chamber_height_um").apply(
            lambda d: pd.Series({"m": np.average(d.mean_vx_um_per_s, weights=d.n_cells),
                                 "s": np.sqrt(np.nansum((d.sem_vx_um_per_s * d.n_cells) ** 2)) / d.n_cells.sum()}),
            include_groups=False).reset_index()
        ax.errorbar(g.chamber_height_um, 60 * g.m, yerr=60 * g.s, marker="o", capsize=3,
                    label=f"PDMS top / {coat} bottom")
    ax.set_xlabel("chamber height (um)")
    ax.set_ylabel("V_x (um/min), mean +/- SEM over cells")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_superplot(cells: pd.DataFrame, path: Path) -> None:
    fig = superplot_figure(cells)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def superplot_figure(cells: pd.DataFrame):
    """The SuperPlot (V_x in um/min): cells as dots and day means as large dots, coloured by day,
    with a legend naming each day's colour."""
    v = cells[cells["vx_um_per_s"].notna()]
    conds = v.groupby(["bottom_coating", "chamber_height_um"]).size().index.tolist()
    days = sorted(v["day"].astype(str).unique())
    colors = {d: plt.cm.tab10(i % 10) for i, d in enumerate(days)}
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(conds)), 4))
    rng = np.random.default_rng(0)  # jitter only
    for i, (coat, h) in enumerate(conds):
        g = v[(v.bottom_coating == coat) & (v.chamber_height_um == h)]
        for d, gd in g.groupby(g["day"].astype(str)):
            ax.scatter(i + rng.uniform(-0.25, 0.25, len(gd)), 60 * gd.vx_um_per_s, s=6,
                       color=colors[d], alpha=0.4)
            ax.scatter([i], [60 * gd.vx_um_per_s.mean()], s=70, color=colors[d], edgecolor="k", zorder=3)
    ax.set_xticks(range(len(conds)), [f"{c}\n{h:g} um" for c, h in conds])
    ax.set_ylabel("V_x (um/min)")
    ax.set_title("SuperPlot: cells (dots), day means (large dots)", fontsize=10)
    handles = [plt.Line2D([], [], ls="", marker="o", markersize=7, markerfacecolor=colors[d],
                          markeredgecolor="k", label=f"day {d}") for d in days]
    if handles:
        ax.legend(handles=handles, title="day", fontsize=7, title_fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def plot_area_ratio(cells: pd.DataFrame, path: Path) -> None:
    r = cells[cells["area_ratio_bottom_over_top"].notna()]
    conds = r.groupby(["bottom_coating", "chamber_height_um"]).size().index.tolist()
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(conds)), 4))
    data = [r[(r.bottom_coating == c) & (r.chamber_height_um == h)].area_ratio_bottom_over_top
            for c, h in conds]
    if data:
        ax.boxplot(data, tick_labels=[f"{c}\n{h:g} um" for c, h in conds])
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_ylabel("contact area ratio, bottom / top")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_speed_vs_gradient(conditions: pd.DataFrame, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 4))
    c = conditions.assign(gradient_nM_per_um=GRADIENT_C0_NM / conditions.chamber_length_um)
    for (coat, h), g in c.groupby(["bottom_coating", "chamber_height_um"]):
        g = g.sort_values("gradient_nM_per_um")
        ax.errorbar(g.gradient_nM_per_um, 60 * g.mean_vx_um_per_s, yerr=60 * g.sem_vx_um_per_s,
                    marker="o", capsize=3, label=f"{coat}, {h:g} um")
    ax.set_xlabel("cAMP gradient (nM/um)")
    ax.set_ylabel("V_x (um/min)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_track_overlay(tracks: pd.DataFrame, manifest: pd.DataFrame, path: Path) -> None:
    """Filtered tracks drawn over the first frame of the first DIC file."""
    dic = manifest[manifest.kind == "dic"]
    if dic.empty or tracks.empty:
        return
    row = dic.iloc[0]
    opt = lambda k: None if k not in row or pd.isna(row[k]) else row[k]  # noqa: E731
    with open_stack(row["path"], pixel_size_um=opt("pixel_size_um"), require_pixel=False,
                    channel=None if opt("channel") is None else int(opt("channel")),
                    series=None if opt("series") is None else int(opt("series"))) as st:
        img = st.frame(0)
    t = tracks[tracks.file == Path(row["path"]).name]
    fig, ax = plt.subplots(figsize=(8, 8 * img.shape[0] / img.shape[1]))
    ax.imshow(img, cmap="gray")
    for _, g in t.groupby("segment"):
        ax.plot(g.x, g.y, lw=1)
    ax.set_title(f"QC: filtered tracks on frame 0 of {Path(row['path']).name}")
    ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def md_cell(v, floatfmt: str = ".4g") -> str:
    """One markdown table cell: a float formatted, a ``|`` escaped (``\\|``) so that a label such
    as ``chamber_height_um=5.0 | bottom_coating=PEG`` stays one cell, a line break made a space."""
    return markdown_cell(format(v, floatfmt) if isinstance(v, (float, np.floating)) else str(v))


def _md_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    if df.empty:
        return "(none)\n"
    cols = [md_cell(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(md_cell(v, floatfmt) for v in r) + " |")
    return "\n".join(lines) + "\n"


def speeds_per_min(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` with every ``*_um_per_s`` column in um/min (renamed ``*_um_per_min``), in
    place of the original column: the report's tables give speeds in one unit, um/min."""
    out = df.copy()
    for c in [c for c in out.columns if c.endswith("_um_per_s")]:
        out[c] = 60 * out[c]
    return out.rename(columns={c: c[: -len("_um_per_s")] + "_um_per_min"
                               for c in out.columns if c.endswith("_um_per_s")})


def write_report(out: Path, *, cells: pd.DataFrame, conditions: pd.DataFrame,
                 comparisons: pd.DataFrame, tracks: pd.DataFrame, manifest: pd.DataFrame,
                 settings: dict, zprofiles: pd.DataFrame | None = None) -> Path:
    out = Path(out)
    figs = []
    if len(conditions) and "mean_vx_um_per_s" in conditions and conditions["mean_vx_um_per_s"].notna().any():
        plot_speed_vs_height(conditions[conditions.mean_vx_um_per_s.notna()], out / "speed_vs_height.png")
        plot_superplot(cells, out / "superplot.png")
        plot_speed_vs_gradient(conditions[conditions.mean_vx_um_per_s.notna()], out / "speed_vs_gradient.png")
        figs += ["speed_vs_height.png", "superplot.png", "speed_vs_gradient.png"]
    if cells["area_ratio_bottom_over_top"].notna().any():
        plot_area_ratio(cells, out / "area_ratio.png")
        figs.append("area_ratio.png")
    plot_track_overlay(tracks, manifest, out / "qc_tracks.png")
    if (out / "qc_tracks.png").exists():
        figs.append("qc_tracks.png")
    show = speeds_per_min(conditions)
    key = ["condition_a", "condition_b", "n_cells_a", "n_cells_b", "n_days_a", "n_days_b",
           "mean_vx_a_um_per_s", "mean_vx_b_um_per_s", "p_t_student_cells", "p_t_welch_cells",
           "p_t_day_means", "p_mixed_model_day", "p_t_day_means_holm", "hedges_g_cells"]
    comp = speeds_per_min(comparisons[[c for c in key if c in comparisons]] if len(comparisons)
                          else comparisons)
    text = [
        "# cellwet experiment report\n",
        f"{int(cells['vx_um_per_s'].notna().sum())} tracked cells (DIC) and "
        f"{int(cells['area_ratio_bottom_over_top'].notna().sum())} cells with contact areas "
        f"(confocal), {cells['day'].nunique() if 'day' in cells else 0} experiment days.\n",
        "## What N means\n",
        "A *cell* is one filtered track segment (no encounter with another cell for more than "
        f"{settings['min_frames']} frames, at least {settings['end_margin_um']:g} um from the chamber "
        f"ends); V_x is the mean over its velocities from positions {settings['lag_s']:g} s apart. "
        "A *day* is an independent replicate. Cell-level p-values (the paper's tests) treat cells "
        "as independent and overstate the evidence when days differ; the day-level t-test and the "
        "mixed model (day as random intercept) do not. Holm-adjusted p-values correct for the "
        "number of comparisons.\n",
        "Speeds in every table below are in um/min (the CSV files keep um/s).\n",
        "## Conditions (speeds in um/min)\n", _md_table(show),
        "## Comparisons (speeds in um/min)\n",
        "Speeds: unpaired t-test on cells (Student and Welch), Welch t-test on day means, linear "
        "mixed model with day as random effect; Hedges' g on cells. Area ratios "
        "(bottom/top): Wilcoxon rank-sum on cells and on day medians (see stats.csv).\n",
        _md_table(comp),
        "## Figures\n", *[f"![{f}]({f})\n" for f in figs],
    ]
    if zprofiles is not None and len(zprofiles):
        text += ["## z-profiles\n", "Mean LimE intensity per slice, normalised: zprofiles.csv\n"]
    text += ["## Settings\n", "```\n" + "\n".join(f"{k} = {v}" for k, v in settings.items()) + "\n```\n"]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(text))
    return path
