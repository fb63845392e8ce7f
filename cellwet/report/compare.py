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
from cellwet.outputs import OutDir, is_blank, provenance, read_table, save_figure, write_csv, write_json

MODEL_COLUMNS = ["chamber_height_um", "bottom_coating", "speed_um_per_s"]
POSITIVE = "a finite positive number"
SPEED = "a finite speed"  # signed: a cell of the model may crawl backwards


def read_model(path: str | Path) -> pd.DataFrame:
    """The model's predictions (a CSV, or a folder holding model_predictions.csv), checked: one row
    per (chamber_height_um, bottom_coating), each named; finite positive heights; finite speeds,
    empty only on a row whose ``error`` says why (a failed simulation of ``cellwet predict``); the
    optional contact ratio and H_eff numbers (finite, >= 0) or empty."""
    return _read_model(path)[0]


def _read_model(path: str | Path) -> tuple[pd.DataFrame, Path]:
    p = Path(path)
    f = p / "model_predictions.csv" if p.is_dir() else p
    if not f.is_file():
        raise CellwetError(f"model {path}: expected a CSV or a folder holding model_predictions.csv")
    m = read_table(f, what="model", required=MODEL_COLUMNS)
    if m.empty:
        raise CellwetError(f"model {f}: holds no rows")
    optional = [c for c in ("contact_ratio_bottom_over_top", "effective_height_um") if c in m]
    m = _numeric(m, f, "model", ["chamber_height_um", "speed_um_per_s", *optional])
    m = _coating(m, f, "model")
    _in_range(m, f, "model", "chamber_height_um", POSITIVE, np.isfinite(m.chamber_height_um)
              & (m.chamber_height_um > 0))
    failed = ~m["error"].map(is_blank) if "error" in m else pd.Series(False, index=m.index)
    speed = m.speed_um_per_s
    _in_range(m, f, "model", "speed_um_per_s", SPEED + " (empty only where the row's error says why)",
              np.isfinite(speed) | (speed.isna() & failed))
    for c in optional:
        _in_range(m, f, "model", c, "a finite number >= 0 (or empty)",
                  m[c].isna() | (np.isfinite(m[c]) & (m[c] >= 0)))
    dup = m.duplicated(["chamber_height_um", "bottom_coating"], keep=False)
    if dup.any():
        d = m[dup]
        h, c = d.chamber_height_um.iloc[0], d.bottom_coating.iloc[0]
        rows = [i + 2 for i in np.flatnonzero(dup & (m.chamber_height_um == h) & (m.bottom_coating == c))]
        more = d.groupby(["chamber_height_um", "bottom_coating"]).ngroups - 1
        raise CellwetError(f"model {f}, rows {', '.join(map(str, rows))}: chamber_height_um {h:g}, "
                           f"bottom_coating {c} given {len(rows)} times"
                           + (f" ({more} more condition(s) repeated)" if more else "")
                           + "; expected one row per condition")
    return m, f


def _numeric(df: pd.DataFrame, f, what: str, cols: list[str]) -> pd.DataFrame:
    df = df.copy()
    for c in cols:
        v = pd.to_numeric(df[c], errors="coerce")
        bad = df[c].notna() & v.isna()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise CellwetError(f"{what} {f}, row {i + 2}: {c} = {df[c].iloc[i]!s} is not a number")
        df[c] = v.astype(float)
    return df


def _in_range(df: pd.DataFrame, f, what: str, c: str, expected: str, ok: pd.Series) -> None:
    """Refuse the first row of column ``c`` (numbers or NaN) that ``ok`` does not hold, named."""
    if not ok.all():
        i = int(np.flatnonzero(~ok.to_numpy())[0])
        v = df[c].iloc[i]
        raise CellwetError(f"{what} {f}, row {i + 2}: {c} = {'empty' if np.isnan(v) else f'{v:g}'}; "
                           f"expected {expected}")


def _coating(df: pd.DataFrame, f, what: str) -> pd.DataFrame:
    """``bottom_coating`` as text, refused where empty (a condition without a coating matches none)."""
    blank = df["bottom_coating"].map(is_blank)
    if blank.any():
        raise CellwetError(f"{what} {f}: {int(blank.sum())} row(s) with an empty bottom_coating (first: row "
                           f"{int(np.flatnonzero(blank)[0]) + 2}); expected a coating on every row")
    df = df.copy()
    df["bottom_coating"] = df["bottom_coating"].astype(str).str.strip()
    return df


EXPERIMENT_COLUMNS = ["vx_um_per_s", "bottom_coating", "chamber_height_um", "day"]


def read_experiment(experiment: str | Path) -> pd.DataFrame:
    """An analysed experiment's cells.csv (``cellwet analyze`` writes every row with a day, a coating
    and a finite positive height; V_x and area ratio finite, or empty where a cell has none),
    checked: anything else is refused with the row or the count named."""
    exp = Path(experiment)
    f = exp / "cells.csv"
    if not f.is_file():
        raise CellwetError(f"experiment {exp}: no cells.csv (run cellwet analyze first)")
    cells = read_table(f, what="experiment", required=EXPERIMENT_COLUMNS)
    ratio = [c for c in ("area_ratio_bottom_over_top",) if c in cells]
    cells = _numeric(cells, f, "experiment", ["vx_um_per_s", "chamber_height_um", *ratio])
    if cells["vx_um_per_s"].notna().sum() == 0:
        raise CellwetError(f"experiment {f}: no cell has a V_x (vx_um_per_s); nothing to compare")
    no_day = cells["day"].map(is_blank)
    if no_day.any():
        raise CellwetError(f"experiment {f}: {int(no_day.sum())} row(s) with an empty day (first: row "
                           f"{int(np.flatnonzero(no_day)[0]) + 2}); expected the day of every cell (the "
                           "days are the replicates)")
    cells = _coating(cells, f, "experiment")
    h = cells.chamber_height_um
    _in_range(cells, f, "experiment", "chamber_height_um", POSITIVE, np.isfinite(h) & (h > 0))
    _in_range(cells, f, "experiment", "vx_um_per_s", "a finite speed (or empty)",
              cells.vx_um_per_s.isna() | np.isfinite(cells.vx_um_per_s))
    for c in ratio:
        _in_range(cells, f, "experiment", c, "a finite number >= 0 (or empty)",
                  cells[c].isna() | (np.isfinite(cells[c]) & (cells[c] >= 0)))
    return cells


def _conditions(df: pd.DataFrame) -> str:
    keys = sorted(set(zip(df.chamber_height_um, df.bottom_coating)))
    shown = ", ".join(f"{h:g} um {c}" for h, c in keys[:8])
    return shown + (f" and {len(keys) - 8} more" if len(keys) > 8 else "") if keys else "none"


def _check_common(cells: pd.DataFrame, exp_file: Path, mod: pd.DataFrame, mod_file: Path) -> None:
    """Refuse a comparison whose inputs share no coating among the experiment's V_x and the model's
    positive speeds (the agreement's ratios are over those): nothing of one is about the other.
    With a coating in common but no height, the plot still shows both (a model swept at other
    heights) and the agreement is over 0 conditions (the command says so)."""
    v = cells[cells.vx_um_per_s.notna()]
    s = mod[mod.speed_um_per_s > 0]
    if not set(v.bottom_coating) & set(s.bottom_coating):
        raise CellwetError(f"experiment {exp_file} and model {mod_file}: no condition in common; the "
                           f"experiment's V_x are at {_conditions(v)}, the model's positive speeds at "
                           f"{_conditions(s)} (chamber height, bottom coating)")


def compare(experiment: str | Path, model: str | Path, *, out: str | Path, force: bool = False) -> dict:
    exp = Path(experiment)
    cells = read_experiment(exp)
    mod, mod_file = _read_model(model)
    _check_common(cells, exp / "cells.csv", mod, mod_file)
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
