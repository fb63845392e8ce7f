"""The experiment report: tables and the figures a reader would look at.

Figures: V_x vs chamber height per coating with SEM (paper Fig. 4b), a SuperPlot (cells coloured
by day, day means on top; Lord et al. 2020), the contact-area ratio per condition (Fig. 4d),
speed vs gradient steepness (Fig. S11), and a quality-control overlay of the filtered tracks.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet.analysis.io import open_stack
from cellwet.outputs import atomic_write_text, markdown_cell, save_figure
from cellwet.report.style import ONE_COLUMN_IN, TWO_COLUMN_IN, UM, UM_PER_MIN, VX, nice_length, paper_style, scale_bar

GRADIENT_C0_NM = 100.0  # cAMP at the source channel (paper): gradient = C0 / chamber length


def plot_speed_vs_height(conditions: pd.DataFrame, path: Path) -> None:
    with paper_style():
        fig, ax = plt.subplots(figsize=(ONE_COLUMN_IN, 2.8))
        for coat, g in conditions.groupby("bottom_coating"):
            g = g.groupby("chamber_height_um").apply(
                lambda d: pd.Series({"m": np.average(d.mean_vx_um_per_s, weights=d.n_cells),
                                     "s": np.sqrt(np.nansum((d.sem_vx_um_per_s * d.n_cells) ** 2)) / d.n_cells.sum(),
                                     "n": d.n_cells.sum()}),
                include_groups=False).reset_index()
            ax.errorbar(g.chamber_height_um, 60 * g.m, yerr=60 * g.s, marker="o", capsize=2,
                        label=f"PDMS top / {coat} bottom (n = {int(g.n.min())}-{int(g.n.max())} cells)")
        ax.set_xlabel(f"chamber height ({UM})")
        ax.set_ylabel(f"{VX} ({UM_PER_MIN})")
        ax.legend(title="mean ± SEM over cells", frameon=False)
        fig.tight_layout()
        save_figure(fig, path, dpi=300)
    plt.close(fig)


def plot_superplot(cells: pd.DataFrame, path: Path) -> None:
    with paper_style():
        fig = superplot_figure(cells)
        save_figure(fig, path, dpi=300)
    plt.close(fig)


def _condition_ticks(conds, counts=None) -> list[str]:
    """Tick labels of (coating, height) conditions, with ``counts[cond]`` (e.g. "n = 12 / 3 d")."""
    return [f"{c}\n{h:g} {UM}" + (f"\n{counts[(c, h)]}" if counts and (c, h) in counts else "")
            for c, h in conds]


def _day_colours(days) -> dict:
    return {d: plt.cm.tab10(i % 10) for i, d in enumerate(days)}


def _conditions_width_in(n_conditions: int) -> float:
    """A per-condition figure's width: 0.75 in per condition, one to two columns."""
    return min(TWO_COLUMN_IN, max(ONE_COLUMN_IN, 0.75 * n_conditions + 1))


def _day_legend(ax, days, colors: dict, marker: str) -> None:
    """One legend entry per day, in the day's colour and the day markers' shape, right of the axes."""
    handles = [plt.Line2D([], [], ls="", marker=marker, markersize=5, markerfacecolor=colors[d],
                          markeredgecolor="k", label=f"day {d}") for d in days]
    if handles:
        ax.legend(handles=handles, frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))


def superplot_figure(cells: pd.DataFrame):
    """The SuperPlot (V_x in µm/min): cells as dots and day means as large dots, coloured by day,
    with a legend naming each day's colour."""
    v = cells[cells["vx_um_per_s"].notna()]
    conds = v.groupby(["bottom_coating", "chamber_height_um"]).size().index.tolist()
    days = sorted(v["day"].astype(str).unique())
    colors = _day_colours(days)
    fig, ax = plt.subplots(figsize=(_conditions_width_in(len(conds)), 2.8))
    rng = np.random.default_rng(0)  # jitter only
    counts = {}
    for i, (coat, h) in enumerate(conds):
        g = v[(v.bottom_coating == coat) & (v.chamber_height_um == h)]
        counts[(coat, h)] = f"n = {len(g)}, {g['day'].nunique()} d"
        for d, gd in g.groupby(g["day"].astype(str)):
            ax.scatter(i + rng.uniform(-0.25, 0.25, len(gd)), 60 * gd.vx_um_per_s, s=5,
                       color=colors[d], alpha=0.5, lw=0)
            ax.scatter([i], [60 * gd.vx_um_per_s.mean()], s=30, color=colors[d], edgecolor="k", lw=0.5, zorder=3)
    ax.set_xticks(range(len(conds)), _condition_ticks(conds, counts))
    ax.set_ylabel(f"{VX} ({UM_PER_MIN})")
    ax.set_title("cells (small dots), day means (large dots); n cells, days", loc="left")
    _day_legend(ax, days, colors, "o")
    fig.tight_layout()
    return fig


def plot_area_ratio(cells: pd.DataFrame, path: Path) -> None:
    """The contact-area ratio per condition as a SuperPlot: cells as small points coloured by day,
    each day's median as a larger marker, the median of the day medians as a bar, n cells and days
    under each condition; a condition of the experiment without contact areas is named on the plot."""
    r = cells[cells["area_ratio_bottom_over_top"].notna()]
    # every condition of the experiment (groupby drops unknown keys), those without ratios included
    every = cells.groupby(["bottom_coating", "chamber_height_um"]).size().index.tolist()
    conds = sorted(every, key=lambda ch: (str(ch[0]), float(ch[1])))
    days = sorted(r["day"].astype(str).unique()) if "day" in r else []
    colors = _day_colours(days)
    rng = np.random.default_rng(0)  # jitter only
    counts = {}
    with paper_style():
        fig, ax = plt.subplots(figsize=(_conditions_width_in(len(conds)), 2.8))
        for i, (coat, h) in enumerate(conds):
            g = r[(r.bottom_coating == coat) & (r.chamber_height_um == h)]
            if g.empty:
                counts[(coat, h)] = "n = 0"
                ax.text(i, 0.5, "no contact\ndata", ha="center", va="center", fontsize=7, color="0.35",
                        transform=ax.get_xaxis_transform())
                continue
            day_key = g["day"].astype(str)
            counts[(coat, h)] = f"n = {len(g)}, {day_key.nunique()} d"
            meds = []
            for d, gd in g.groupby(day_key):
                ax.scatter(i + rng.uniform(-0.22, 0.22, len(gd)), gd.area_ratio_bottom_over_top, s=5,
                           color=colors[d], alpha=0.5, lw=0)
                meds.append(float(gd.area_ratio_bottom_over_top.median()))
                ax.scatter([i], [meds[-1]], s=30, marker="D", color=colors[d], edgecolor="k", lw=0.5, zorder=3)
            ax.hlines(np.median(meds), i - 0.3, i + 0.3, color="k", lw=1.2, zorder=4)
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_xticks(range(len(conds)), _condition_ticks(conds, counts))
        ax.set_xlim(-0.6, len(conds) - 0.4)
        ax.set_ylabel("contact area ratio, bottom / top")
        ax.set_title("cells (dots), day medians (diamonds), median of days (bar)", loc="left")
        _day_legend(ax, days, colors, "D")
        fig.tight_layout()
        save_figure(fig, path, dpi=300)
    plt.close(fig)


def plot_speed_vs_gradient(conditions: pd.DataFrame, path: Path) -> None:
    """V_x against the cAMP gradient steepness, one line per (coating, height); the conditions are
    spread a little along x (a dodge of 1.5% of the gradient range, or of the gradient when there is
    only one) so that points at one gradient do not hide each other."""
    c = conditions.assign(gradient_nM_per_um=GRADIENT_C0_NM / conditions.chamber_length_um)
    groups = list(c.groupby(["bottom_coating", "chamber_height_um"]))
    grads = np.unique(c.gradient_nM_per_um.dropna())
    span = float(np.ptp(grads)) if len(grads) > 1 else float(grads[0] if len(grads) else 1.0)
    step = 0.015 * span if len(grads) > 1 else 0.04 * span
    heights = sorted(c.chamber_height_um.unique())
    coats = sorted(c.bottom_coating.unique())
    with paper_style():
        fig, ax = plt.subplots(figsize=(ONE_COLUMN_IN + 1.0, 2.8))
        for k, ((coat, h), g) in enumerate(groups):
            g = g.sort_values("gradient_nM_per_um")
            dx = (k - (len(groups) - 1) / 2) * step
            ax.errorbar(g.gradient_nM_per_um + dx, 60 * g.mean_vx_um_per_s, yerr=60 * g.sem_vx_um_per_s,
                        marker="osD^v"[heights.index(h) % 5], color=plt.cm.tab10(coats.index(coat)),
                        ls="-" if coat == coats[0] else "--", capsize=2, label=f"{coat}, {h:g} {UM}")
        if len(grads) == 1:
            ax.set_xticks(grads, [f"{grads[0]:.3g}"])
            ax.set_title(f"one gradient (chamber length {GRADIENT_C0_NM / grads[0]:g} {UM}):\n"
                         "conditions spread along x to be seen apart", loc="left", fontsize=7)
        ax.set_xlabel(f"cAMP gradient (nM/{UM})")
        ax.set_ylabel(f"{VX} ({UM_PER_MIN})")
        ax.legend(title="mean ± SEM over cells", frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))
        fig.tight_layout()
        save_figure(fig, path, dpi=300)
    plt.close(fig)


def plot_track_overlay(tracks: pd.DataFrame, manifest: pd.DataFrame, path: Path) -> None:
    """Filtered tracks drawn over the first frame of the first DIC file, with a scale bar."""
    dic = manifest[manifest.kind == "dic"]
    if dic.empty or tracks.empty:
        return
    row = dic.iloc[0]
    opt = lambda k: None if k not in row or pd.isna(row[k]) else row[k]  # noqa: E731
    with open_stack(row["path"], pixel_size_um=opt("pixel_size_um"), require_pixel=False,
                    channel=None if opt("channel") is None else int(opt("channel")),
                    series=None if opt("series") is None else int(opt("series"))) as st:
        img = st.frame(0)
        px = st.pixel_size_um
    t = tracks[tracks.file == Path(row["path"]).name]
    with paper_style():
        w = TWO_COLUMN_IN
        fig, ax = plt.subplots(figsize=(w, w * img.shape[0] / img.shape[1] + 0.35))
        ax.imshow(img, cmap="gray")
        for _, g in t.groupby("segment"):
            ax.plot(g.x, g.y, lw=1)
        if px:
            scale_bar(ax, length_um=nice_length(0.2 * img.shape[1] * px), pixels_per_um=1 / px)
        ax.set_title(f"QC: filtered tracks on frame 0 of {Path(row['path']).name}", loc="left")
        ax.axis("off")
        fig.tight_layout()
        save_figure(fig, path, dpi=300)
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


ALPHA = 0.05
SPEED_TABLE = ["condition_a", "condition_b", "n_days_a", "n_days_b", "n_cells_a", "n_cells_b",
               "mean_vx_a_um_per_s", "mean_vx_b_um_per_s", "diff_day_means_um_per_s", "p_t_day_means",
               "p_t_day_means_holm", "p_t_student_cells", "p_t_welch_cells", "p_t_welch_cells_holm",
               "p_mixed_model_day", "hedges_g_cells"]
"""The columns of the report's speed comparisons table (stats.csv's, speeds shown in um/min)."""
RATIO_TABLE = ["condition_a", "condition_b", "n_days_a", "n_days_b", "n_cells_a", "n_cells_b",
               "median_ratio_a", "median_ratio_b", "p_ranksum_ratio_day_medians",
               "p_ranksum_ratio_day_medians_holm", "min_p_exact_day_medians", "p_ranksum_ratio_cells",
               "p_ranksum_ratio_cells_holm"]
"""The columns of the report's contact-area-ratio comparisons table."""


def short_condition(label: str) -> str:
    """A stats.csv condition label in words: ``chamber_height_um=5.0 | bottom_coating=PEG |
    chamber_length_um=360.0`` -> ``h = 5 um, PEG, L = 360 um``."""
    words = []
    for part in str(label).split(" | "):
        k, _, v = part.partition("=")
        try:
            num = f"{float(v):g}"
        except ValueError:
            num = v
        words.append({"chamber_height_um": f"h = {num} um", "bottom_coating": v,
                      "chamber_length_um": f"L = {num} um"}.get(k, part))
    return ", ".join(words)


def _pair(r) -> str:
    return f"{short_condition(r.condition_a)} vs {short_condition(r.condition_b)}"


def _g(v) -> str:
    return f"{v:.2g}"


def _p(v) -> str:
    """A p-value in words: 2 significant figures, 3 within 10% of ``ALPHA``, and as many more as
    it takes for the printed value to be on the same side of ``ALPHA`` as the value (0.0496 is
    "0.0496", never "0.05" in a sentence saying "below 0.05")."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(v):
        return f"{v}"
    digits = 3 if abs(v - ALPHA) < 0.1 * ALPHA else 2
    s = f"{v:.{digits}g}"
    while digits < 17 and ((float(s) < ALPHA) != (v < ALPHA) or (float(s) == ALPHA) != (v == ALPHA)):
        digits += 1
        s = f"{v:.{digits}g}"
    return s


def _day_range(df: pd.DataFrame) -> str:
    lo = int(min(df.n_days_a.min(), df.n_days_b.min()))
    hi = int(max(df.n_days_a.max(), df.n_days_b.max()))
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def _speed_sentences(sp: pd.DataFrame) -> list[str]:
    """The speed comparisons in words: each sentence only where its numbers are in ``sp``."""
    if sp.empty:
        return ["No two conditions with tracked cells to compare for V_x.\n"]
    out = []
    d = sp[np.isfinite(sp.p_t_day_means)]
    if d.empty:
        out.append("Day level: no comparison has at least 2 days with tracked cells in both conditions, "
                   "so no day-level p-value is computed.\n")
    else:
        sig = d[d.p_t_day_means_holm < ALPHA]
        head = (f"Day level (the headline; a day is one replicate): Welch t-test on the day means of V_x "
                f"(`p_t_day_means`), Holm-adjusted over the {len(d)} comparison(s) that have one "
                f"(`p_t_day_means_holm`). ")
        if len(sig):
            items = [f"{_pair(r)} (difference of day means {_g(60 * r.diff_day_means_um_per_s)} um/min, "
                     f"{r.n_days_a} vs {r.n_days_b} days: p = {_p(r.p_t_day_means)}, Holm "
                     f"{_p(r.p_t_day_means_holm)})" for r in sig.itertuples()]
            out.append(head + f"{len(sig)} of {len(d)} below {ALPHA:g} after Holm: " + "; ".join(items) + ".\n")
        else:
            r = d.loc[d.p_t_day_means_holm.idxmin()]
            out.append(head + f"None is below {ALPHA:g} after Holm; the smallest: {_pair(r)} (difference "
                       f"of day means {_g(60 * r.diff_day_means_um_per_s)} um/min, {r.n_days_a} vs "
                       f"{r.n_days_b} days: p = {_p(r.p_t_day_means)}, Holm {_p(r.p_t_day_means_holm)}).\n")
    c = sp[np.isfinite(sp.p_t_welch_cells)]
    if len(c):
        out.append(f"Cell level (the paper's tests, Student and Welch t-tests on cells): the Welch test "
                   f"gives p < {ALPHA:g} in {int((c.p_t_welch_cells < ALPHA).sum())} of {len(c)} "
                   f"comparison(s) ({int((c.p_t_welch_cells_holm < ALPHA).sum())} after Holm). These "
                   "count cells as independent samples and overstate the evidence when days differ.\n")
    m = sp[np.isfinite(sp.p_mixed_model_day)]
    warned = sp[sp.mixed_model_warnings.fillna("").astype(str) != ""]
    if len(m):
        text = (f"Mixed model (`p_mixed_model_day`: MixedLM, V_x ~ condition with a random intercept "
                f"per day, Wald z test): p < {ALPHA:g} in {int((m.p_mixed_model_day < ALPHA).sum())} of "
                f"{len(m)} comparison(s). With {_day_range(m)} days per condition the day variance is "
                "poorly estimated and the Wald z ignores that, so its p-values are anticonservative and "
                "are not a headline")
        both = m[np.isfinite(m.p_t_day_means)]
        if len(both):
            below = both[both.p_mixed_model_day < both.p_t_day_means]
            text += f"; it is below the day-means t-test's p in {len(below)} of {len(both)}"
            if len(below):  # "most" names a comparison where it is below, the furthest (in log p)
                tiny = np.finfo(float).tiny  # a p-value of 0 (underflow) has no logarithm
                r = below.loc[(np.log(below.p_t_day_means.clip(lower=tiny))
                               - np.log(below.p_mixed_model_day.clip(lower=tiny))).idxmax()]
                text += f" (most: {_pair(r)}, {_p(r.p_mixed_model_day)} against {_p(r.p_t_day_means)})"
        out.append(text + ".\n")
    elif len(c):
        out.append("Mixed model: no p-value (fewer than 2 days, or the fits failed; see "
                   "`mixed_model_warnings` in stats.csv).\n")
    if len(warned):
        msgs = pd.Series([w for ws in warned.mixed_model_warnings for w in str(ws).split("; ")])
        common = msgs.str.replace(r"\d+\.\d+", "N", regex=True).value_counts()
        out.append(f"The mixed-model fits of {len(warned)} of {len(sp)} comparison(s) warned (stats.csv's "
                   f"`mixed_model_warnings`); most often: \"{markdown_cell(common.index[0])}\" "
                   f"({int(common.iloc[0])}).\n")
    elif len(m):
        out.append("No mixed-model fit warned.\n")
    return out


def _ratio_sentences(rr: pd.DataFrame) -> list[str]:
    """The contact-area-ratio comparisons in words: each sentence only where its numbers are."""
    if rr.empty:
        return ["No contact-area ratios to compare: fewer than two height x coating conditions with "
                "confocal cells that have a ratio.\n"]
    out = [f"Bottom/top contact-area ratios of confocal cells, compared between height x coating "
           f"conditions (the confocal pairs carry no chamber length): {len(rr)} comparison(s); each "
           "row of the table gives both medians over cells and the numbers of cells and days.\n"]
    d = rr[np.isfinite(rr.p_ranksum_ratio_day_medians)]
    if d.empty:
        out.append("Day level: no comparison has at least 2 days with ratios in both conditions, so no "
                   "day-level p-value is computed.\n")
    else:
        head = (f"Day level (the headline): exact Wilcoxon rank-sum (Mann-Whitney U) test on the day "
                f"medians (`p_ranksum_ratio_day_medians`), Holm-adjusted over the {len(d)} comparison(s) "
                "that have one. ")
        sig = d[d.p_ranksum_ratio_day_medians_holm < ALPHA]
        if len(sig):
            items = [f"{_pair(r)} (medians {_g(r.median_ratio_a)} vs {_g(r.median_ratio_b)}, "
                     f"{r.n_days_a} vs {r.n_days_b} days: p = {_p(r.p_ranksum_ratio_day_medians)}, Holm "
                     f"{_p(r.p_ranksum_ratio_day_medians_holm)})" for r in sig.itertuples()]
            head += f"{len(sig)} of {len(d)} below {ALPHA:g} after Holm: " + "; ".join(items) + "."
        else:
            head += (f"None is below {ALPHA:g} after Holm (smallest p = "
                     f"{_p(d.p_ranksum_ratio_day_medians.min())}, Holm "
                     f"{_p(d.p_ranksum_ratio_day_medians_holm.min())}).")
        floor = d.min_p_exact_day_medians
        if np.isfinite(floor).all() and (floor >= ALPHA).all():
            n = sorted({(int(r.n_days_a), int(r.n_days_b)) for r in d.itertuples()})
            head += (f" With {', '.join(f'{a} vs {b}' for a, b in n)} days the smallest p this test can "
                     f"give is {_p(floor.min())} (complete separation of the day medians), so no "
                     f"comparison can reach {ALPHA:g}: more days are needed for a day-level result.")
        out.append(head + "\n")
    c = rr[np.isfinite(rr.p_ranksum_ratio_cells)]
    if len(c):
        out.append(f"Cell level (the paper's test: Wilcoxon rank-sum on cells, normal "
                   f"approximation, `p_ranksum_ratio_cells`): p < {ALPHA:g} in "
                   f"{int((c.p_ranksum_ratio_cells < ALPHA).sum())} of {len(c)} comparison(s) "
                   f"({int((c.p_ranksum_ratio_cells_holm < ALPHA).sum())} after Holm). It counts cells as "
                   "independent samples and overstates the evidence when days differ.\n")
    return out


def comparison_sections(comparisons: pd.DataFrame) -> list[str]:
    """The report's comparisons (:func:`cellwet.stats.compare_conditions`'s table): for V_x and
    for the contact-area ratio, sentences stating the day-level headline, the paper's cell-level
    tests and (V_x) the mixed model with its caveat, then a table (speeds in um/min). A sentence
    is written only where the numbers it quotes are in ``comparisons``; ``comparisons`` is not
    modified."""
    c = comparisons if "quantity" in comparisons else comparisons.assign(quantity="vx_um_per_s")
    c = c.reindex(columns=list(dict.fromkeys([*c.columns, *SPEED_TABLE, *RATIO_TABLE, "mixed_model_warnings"])))
    sp, rr = c[c.quantity == "vx_um_per_s"], c[c.quantity == "area_ratio_bottom_over_top"]
    text = ["## Comparisons of V_x (speeds in um/min)\n", *_speed_sentences(sp)]
    if len(sp):
        text.append(_md_table(speeds_per_min(sp[[c for c in SPEED_TABLE if c in sp]])))
    text += ["## Comparisons of the contact-area ratio\n", *_ratio_sentences(rr)]
    if len(rr):
        text.append(_md_table(rr[[c for c in RATIO_TABLE if c in rr]]))
    return text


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
    text = [
        "# cellwet experiment report\n",
        f"{int(cells['vx_um_per_s'].notna().sum())} tracked cells (DIC) and "
        f"{int(cells['area_ratio_bottom_over_top'].notna().sum())} cells with contact areas "
        f"(confocal), {cells['day'].nunique() if 'day' in cells else 0} experiment days.\n",
        "## What N means\n",
        "A *cell* is one filtered track segment (no encounter with another cell for more than "
        f"{settings['min_frames']} frames, at least {settings['end_margin_um']:g} um from the chamber "
        f"ends); V_x is the mean over its velocities from positions {settings['lag_s']:g} s apart. "
        "A *day* is an independent replicate, and the headline tests compare days: a Welch t-test on "
        "day means of V_x and an exact Wilcoxon rank-sum test on day medians of the contact-area "
        "ratio, Holm-adjusted for the number of comparisons. Cell-level p-values (the paper's tests) "
        "treat cells as independent and overstate the evidence when days differ. The mixed model "
        "(day as random intercept) is given beside them; with few days its Wald p-value is "
        "anticonservative.\n",
        "Speeds in every table below are in um/min (the CSV files keep um/s).\n",
        "## Conditions (speeds in um/min)\n", _md_table(show),
        *comparison_sections(comparisons),
        "## Figures\n", *[f"![{f}]({f})\n" for f in figs],
    ]
    if zprofiles is not None and len(zprofiles):
        text += ["## z-profiles\n", "Mean LimE intensity per slice, normalised: zprofiles.csv\n"]
    text += ["## Settings\n", "```\n" + "\n".join(f"{k} = {v}" for k, v in settings.items()) + "\n```\n"]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(text))
    return path
