"""Model-vs-experiment plots: V_x vs chamber height per coating, experiment (mean +/- SEM over
the day means, n days; the day means shown) beside the model, absolute and normalised to each series' mean (the paper
compares only qualitatively); area ratio vs the model's bottom/top contact ratio where the model
gives one."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import OutDir, provenance, read_table, save_figure, write_csv, write_json

MODEL_COLUMNS = ["chamber_height_um", "bottom_coating", "speed_um_per_s"]


def read_model(path: str | Path) -> pd.DataFrame:
    p = Path(path)
    f = p / "model_predictions.csv" if p.is_dir() else p
    if not f.is_file():
        raise CellwetError(f"model {path}: expected a CSV or a folder holding model_predictions.csv")
    m = read_table(f, what="model", required=MODEL_COLUMNS)
    if m.empty:
        raise CellwetError(f"model {f}: holds no rows")
    return _numeric(m, f, "model", ["chamber_height_um", "speed_um_per_s"])


def _numeric(df: pd.DataFrame, f, what: str, cols: list[str]) -> pd.DataFrame:
    df = df.copy()
    for c in cols:
        v = pd.to_numeric(df[c], errors="coerce")
        bad = df[c].notna() & v.isna()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise CellwetError(f"{what} {f}, row {i + 2}: {c} = {df[c].iloc[i]!s} is not a number")
        df[c] = v
    return df


EXPERIMENT_COLUMNS = ["vx_um_per_s", "bottom_coating", "chamber_height_um", "day"]


def compare(experiment: str | Path, model: str | Path, *, out: str | Path, force: bool = False) -> dict:
    exp = Path(experiment)
    if not (exp / "cells.csv").is_file():
        raise CellwetError(f"experiment {exp}: no cells.csv (run cellwet analyze first)")
    cells = _numeric(read_table(exp / "cells.csv", what="experiment", required=EXPERIMENT_COLUMNS),
                     exp / "cells.csv", "experiment", ["vx_um_per_s", "chamber_height_um"])
    if cells["vx_um_per_s"].notna().sum() == 0:
        raise CellwetError(f"experiment {exp / 'cells.csv'}: no cell has a V_x (vx_um_per_s); "
                           "nothing to compare")
    mod = read_model(model)
    with OutDir(out, force=force, command="compare") as outp:
        res = _compare_into(outp, cells, mod, exp, model, plt)
    return dict(figure=str(Path(out) / "compare.png"), table=res, agreement=agreement(res))


def agreement(table: pd.DataFrame) -> dict:
    """How far the experiment's condition means follow the model's speeds.

    Over the n conditions that have both, with e_i the experiment's mean V_x and m_i the model's
    speed: the slope through the origin ``s = sum e_i m_i / sum m_i^2`` (1: the experiment
    moves at the model's speeds), the ratios ``e_i / m_i`` (their median and range), and Pearson's
    r between e and m (the model's ordering of the conditions; n >= 3). Empty (NaN) without
    conditions in common."""
    j = table.dropna(subset=["exp_mean_vx_um_per_s", "speed_um_per_s"])
    j = j[j.speed_um_per_s > 0]
    n = len(j)
    e, m = j.exp_mean_vx_um_per_s.to_numpy(float), j.speed_um_per_s.to_numpy(float)
    ratio = e / m if n else np.array([])
    r = (float(np.corrcoef(e, m)[0, 1]) if n >= 3 and e.std() > 0 and m.std() > 0 else float("nan"))
    return {"n_conditions": n,
            "slope_exp_over_model": float((e * m).sum() / (m * m).sum()) if n else float("nan"),
            "median_exp_over_model": float(np.median(ratio)) if n else float("nan"),
            "min_exp_over_model": float(ratio.min()) if n else float("nan"),
            "max_exp_over_model": float(ratio.max()) if n else float("nan"),
            "pearson_r": r}


MARKERS = "osD^vP*X"


def _compare_into(outp, cells, mod, exp, model, plt):
    from cellwet.report.style import TWO_COLUMN_IN, UM, UM_PER_MIN, VX, paper_style

    v = cells[cells["vx_um_per_s"].notna()]
    g = v.groupby(["bottom_coating", "chamber_height_um"])["vx_um_per_s"]
    e = g.agg(["mean", "sem", "size"]).reset_index()
    dm = v.groupby(["bottom_coating", "chamber_height_um", "day"])["vx_um_per_s"].mean().reset_index()
    # the error bars: mean +/- SEM over the day means (days are the replicates), n days per point
    dd = dm.groupby(["bottom_coating", "chamber_height_um"])["vx_um_per_s"].agg(
        d_mean="mean", d_sem="sem", n_days="size").reset_index()
    n_days = sorted(set(dd.n_days.astype(int)))
    n_text = f"{n_days[0]}" if len(n_days) == 1 else f"{n_days[0]}-{n_days[-1]}"
    with paper_style():
        fig, axes = plt.subplots(1, 3, figsize=(TWO_COLUMN_IN, 2.6))
        for i, (coat, ge) in enumerate(dd.groupby("bottom_coating")):
            c = plt.cm.tab10(i)
            ge = ge.sort_values("chamber_height_um")
            axes[0].errorbar(ge.chamber_height_um, 60 * ge.d_mean, yerr=60 * ge.d_sem.fillna(0), marker="o",
                             color=c, capsize=2, label=f"experiment, {coat}")
            d = dm[dm.bottom_coating == coat]
            axes[0].scatter(d.chamber_height_um, 60 * d.vx_um_per_s, color=c, s=8, alpha=0.5, lw=0)
            gm = mod[mod.bottom_coating == coat].sort_values("chamber_height_um")
            if len(gm):
                axes[0].plot(gm.chamber_height_um, 60 * gm.speed_um_per_s, "--", color=c, label=f"model, {coat}")
                axes[1].plot(gm.chamber_height_um, gm.speed_um_per_s / gm.speed_um_per_s.mean(), "--", color=c)
            norm = ge.d_mean.mean()
            axes[1].errorbar(ge.chamber_height_um, ge.d_mean / norm, yerr=ge.d_sem.fillna(0) / norm, marker="o",
                             color=c, capsize=2)
        for ax in axes[:2]:
            ax.set_xlabel(f"chamber height ({UM})")
        axes[0].set_ylabel(f"{VX} ({UM_PER_MIN})")
        axes[0].legend(loc="best", frameon=False)
        axes[0].set_title("a  absolute", loc="left")
        axes[1].set_ylabel(f"{VX} / mean over heights")
        axes[1].set_title("b  normalised per series", loc="left")
        if "area_ratio_bottom_over_top" in cells and "contact_ratio_bottom_over_top" in mod:
            r = cells.dropna(subset=["area_ratio_bottom_over_top"]).groupby(
                ["bottom_coating", "chamber_height_um"])["area_ratio_bottom_over_top"].median().reset_index()
            j = r.merge(mod, on=["bottom_coating", "chamber_height_um"])
            # colour = coating, marker = height, named in a legend: no labels beside the points to overlap
            coats = sorted(j.bottom_coating.unique())
            heights = sorted(j.chamber_height_um.unique())
            for _, row in j.iterrows():
                axes[2].scatter(row.contact_ratio_bottom_over_top, row.area_ratio_bottom_over_top, s=18,
                                color=plt.cm.tab10(coats.index(row.bottom_coating)),
                                marker=MARKERS[heights.index(row.chamber_height_um) % len(MARKERS)])
            handles = [plt.Line2D([], [], ls="", marker="o", color=plt.cm.tab10(k), label=cname)
                       for k, cname in enumerate(coats)]
            handles += [plt.Line2D([], [], ls="", marker=MARKERS[k % len(MARKERS)], color="0.3",
                                   label=f"{h:g} {UM}") for k, h in enumerate(heights)]
            lim = [0, max(1.5, float(np.nanmax(j[["contact_ratio_bottom_over_top",
                                                   "area_ratio_bottom_over_top"]].to_numpy(), initial=1)))]
            axes[2].plot(lim, lim, color="grey", lw=0.8)
            if handles:
                axes[2].legend(handles=handles, loc="upper left", frameon=False, handletextpad=0.2)
        axes[2].set_xlabel("model contact ratio, bottom/top")
        axes[2].set_ylabel("median area ratio, bottom/top")
        axes[2].set_title("c  contact ratio", loc="left")
        fig.text(0.01, 0.01, f"Points and error bars: mean ± SEM over days (n = {n_text} days per point); "
                 "small dots: day means; dashed: model.", fontsize=7, ha="left", va="bottom")
        fig.tight_layout(rect=(0, 0.06, 1, 1))
        save_figure(fig, outp / "compare.png", dpi=300)
    plt.close(fig)
    table = e.rename(columns={"mean": "exp_mean_vx_um_per_s", "sem": "exp_sem_vx_um_per_s",
                              "size": "n_cells"}).merge(
        mod, on=["bottom_coating", "chamber_height_um"], how="left")
    table["exp_over_model_speed"] = table.exp_mean_vx_um_per_s / table.speed_um_per_s
    write_csv(outp / "compare.csv", table)
    write_json(outp / "agreement.json", agreement(table))
    write_json(outp / "run.json", provenance(command="compare", experiment=str(exp), model=str(model)))
    return table
