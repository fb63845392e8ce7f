r"""The data of a fit (day-level summaries per condition) and its likelihood.

Days, not cells, are the replicates: cells of one day share a chamber, a batch and a microscope
session, so they are not independent draws (docs/analysis.md). For each condition c (chamber
height, bottom coating) and observable, each day d gives one value :math:`y_{cd}` (the day's
mean V_x over its cells; for the bottom/top contact ratio the day's median over its cells), and the
datum is

.. math::

    \bar y_c = \frac{1}{n_c} \sum_d y_{cd}, \qquad
    s_c = \frac{\operatorname{sd}(y_{c\cdot})}{\sqrt{n_c}} \quad (\text{ddof } 1),

with :math:`n_c \ge` ``min_days`` days (a condition with fewer is excluded and listed). The model
value :math:`m_c(\theta)` (from the surrogate) is compared with a total variance

.. math::

    \sigma_c^2(\theta) = s_c^2 + (\varepsilon_\mathrm{num}\, m_c)^2 + e_{\mathrm{LOO},c}^2
                         + (\delta\, m_c)^2,

where :math:`\varepsilon_\mathrm{num}` is the preset's relative numerical error
(:data:`cellwet.fit.config.MODEL_RELATIVE_ERROR`), :math:`e_{\mathrm{LOO},c}` the surrogate's
leave-one-out RMS error for that condition and observable, and :math:`\delta` the optional model
discrepancy (``likelihood.discrepancy_relative``). The log-likelihood is a sum over conditions and
observables of

.. math::

    \text{normal:}\quad -\tfrac12 r_c^2 - \log\sigma_c - \tfrac12\log 2\pi, \qquad
    \text{student\_t:}\quad \log t_{\nu_c}(r_c) - \log\sigma_c, \quad \nu_c = n_c - 1,

with :math:`r_c = (\bar y_c - m_c)/\sigma_c`. The Student t (the default) is the marginal of the
day mean when the day-to-day spread is estimated from the same few days (a normal day-level
model with the Jeffreys prior on its sd): with 2-4 days a normal likelihood with :math:`s_c` taken
as exact is over-confident.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import special

from cellwet import CellwetError

# the cells.csv column each observable is read from, and the per-day reduction
DATA_COLUMN = {"vx_um_per_s": "vx_um_per_s", "contact_ratio_bottom_over_top": "area_ratio_bottom_over_top"}
DAY_STATISTIC = {"vx_um_per_s": "mean", "contact_ratio_bottom_over_top": "median"}
CELLS_COLUMNS = ("day", "chamber_height_um", "bottom_coating")
DATA_TABLE_COLUMNS = ["chamber_height_um", "bottom_coating", "observable", "n_cells", "n_days",
                      "day_statistic", "mean", "sem", "day_values"]


def day_values(cells: pd.DataFrame, observable: str) -> pd.DataFrame:
    """One row per (height, coating, day): the day's mean V_x (or median contact ratio) and its cells."""
    col = DATA_COLUMN[observable]
    sub = cells.loc[cells[col].notna(), list(CELLS_COLUMNS) + [col]]
    g = sub.groupby(["chamber_height_um", "bottom_coating", "day"], sort=True)[col]
    out = g.agg(DAY_STATISTIC[observable]).rename("value").to_frame()
    out["n_cells"] = g.count()
    return out.reset_index()


def condition_data(cells: pd.DataFrame, observables, *, min_days: int = 2) -> tuple[pd.DataFrame, list[dict]]:
    """The fit's data: per condition and observable the mean of the day values and its SEM over days.

    Returns (table with :data:`DATA_TABLE_COLUMNS`, the excluded conditions with the reason). A
    condition measured on fewer than ``min_days`` days is excluded (its SEM over days is undefined
    or one difference), never given a made-up error."""
    rows, excluded = [], []
    for obs in observables:
        dv = day_values(cells, obs)
        for (h, c), g in dv.groupby(["chamber_height_um", "bottom_coating"], sort=True):
            n = len(g)
            vals = g["value"].to_numpy(float)
            if n < min_days:
                excluded.append(dict(chamber_height_um=float(h), bottom_coating=str(c), observable=obs,
                                     n_days=n, reason=f"{n} day(s) < min_days = {min_days}"))
                continue
            rows.append(dict(chamber_height_um=float(h), bottom_coating=str(c), observable=obs,
                             n_cells=int(g["n_cells"].sum()), n_days=n, day_statistic=DAY_STATISTIC[obs],
                             mean=float(vals.mean()), sem=float(vals.std(ddof=1) / np.sqrt(n)),
                             day_values=";".join(f"{d}:{v:.6g}" for d, v in zip(g["day"], vals))))
    return pd.DataFrame(rows, columns=DATA_TABLE_COLUMNS), excluded


def read_cells(analysis_dir, observables, *, source: str = "") -> pd.DataFrame:
    """cells.csv of a ``cellwet analyze`` folder, checked for the columns the observables need and
    for values no cell can have (a row is never dropped silently: a cell without a speed or a ratio,
    an empty value, is left out of that observable only)."""
    from pathlib import Path

    from cellwet.outputs import read_table

    d = Path(analysis_dir)
    f = d / "cells.csv"
    if not d.is_dir():
        raise CellwetError(f"analysis folder {d}: not found (expected a `cellwet analyze` output folder)")
    if not f.is_file():
        raise CellwetError(f"analysis folder {d}: no cells.csv (run cellwet analyze first)")
    cells = read_table(f, what="analysis", required=list(CELLS_COLUMNS))
    for obs in observables:
        col = DATA_COLUMN[obs]
        if col not in cells.columns or pd.to_numeric(cells[col], errors="coerce").notna().sum() == 0:
            raise CellwetError(f"{source or 'config'}: observables: {obs} needs {col} in {f}, and no cell has "
                               "one (drop the observable, or analyse the confocal pairs)")
    for col in CELLS_COLUMNS:
        _refuse(f, cells, col, _blank(cells[col]), "without a value", f"a {col} for every cell (fill it in "
                "or remove those rows)")
    used = [DATA_COLUMN[o] for o in observables]
    for col in ["chamber_height_um"] + used:
        num = pd.to_numeric(cells[col], errors="coerce")
        bad = num.isna() & cells[col].notna()
        if bad.any():
            raise CellwetError(f"analysis {f}: column {col}: {cells[col][bad].iloc[0]!r} is not a number")
        cells[col] = num
    h = cells["chamber_height_um"].to_numpy(float)
    _refuse(f, cells, "chamber_height_um", ~(np.isfinite(h) & (h > 0)), "not a positive finite height",
            "a chamber height in um > 0")
    if "vx_um_per_s" in used:
        _refuse(f, cells, "vx_um_per_s", np.isinf(cells["vx_um_per_s"].to_numpy(float)), "not finite",
                "a finite speed in um/s (empty for a cell without one)")
    if "area_ratio_bottom_over_top" in used:
        r = cells["area_ratio_bottom_over_top"].to_numpy(float)
        # 0 is a cell with no bottom contact (cellwet analyze writes it); empty, a cell without a pair
        _refuse(f, cells, "area_ratio_bottom_over_top", np.isinf(r) | (r < 0), "negative or not finite",
                "a bottom/top area ratio >= 0 (empty for a cell without a confocal pair)")
    cells["bottom_coating"] = cells["bottom_coating"].astype(str)
    return cells


def _blank(col: pd.Series) -> np.ndarray:
    from cellwet.outputs import is_blank

    return col.isna().to_numpy() | col.map(is_blank).to_numpy(bool)


def _refuse(f, cells: pd.DataFrame, col: str, bad: np.ndarray, what: str, expected: str) -> None:
    """One line naming the file, the column, how many rows are bad and the first (its line in the file)."""
    bad = np.asarray(bad, bool)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        first = "" if what == "without a value" else f", {float(cells[col].iloc[i]):g}"
        raise CellwetError(f"analysis {f}: column {col}: {int(bad.sum())} row(s) {what} (the first: data row "
                           f"{i + 1}{first}); expected {expected}")


def total_sd(model, sem, *, model_relative_error: float, loo_rmse, discrepancy_relative: float = 0.0):
    r""":math:`\sigma = \sqrt{s^2 + (\varepsilon m)^2 + e_\mathrm{LOO}^2 + (\delta m)^2}` (broadcasts)."""
    m = np.asarray(model, float)
    return np.sqrt(np.asarray(sem, float) ** 2 + (model_relative_error * m) ** 2
                   + np.asarray(loo_rmse, float) ** 2 + (discrepancy_relative * m) ** 2)


def log_likelihood_terms(y, model, sigma, n_days, *, form: str = "student_t"):
    r"""Per-datum log-likelihood (see the module doc); ``model``, ``sigma`` may carry a leading
    batch axis (walkers), ``y`` and ``n_days`` are per datum."""
    y = np.asarray(y, float)
    r = (y - model) / sigma
    if form == "normal":
        return -0.5 * r ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)
    nu = np.asarray(n_days, float) - 1.0
    logc = special.gammaln((nu + 1) / 2) - special.gammaln(nu / 2) - 0.5 * np.log(nu * np.pi)
    return logc - (nu + 1) / 2 * np.log1p(r ** 2 / nu) - np.log(sigma)
