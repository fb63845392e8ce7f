"""Statistics per condition: summaries, the paper's cell-level tests and replicate-level tests.

A *day* is the replicate: the headline tests are on days, an exact Wilcoxon rank-sum
(Mann-Whitney U) test on day medians of the contact-area ratio and a Welch t-test on day means of
V_x, Holm-corrected over the family of comparisons. Beside them the paper's tests on cells
(Student and Welch t-tests on V_x, the Wilcoxon rank-sum test on contact-area ratios), which
count cells as independent samples and so inflate false positives when days differ (Lord et al.
2020, SuperPlots), a linear mixed model with day as a random intercept (statsmodels MixedLM; its
Wald p-value is anticonservative with few days, and its warnings are recorded, never raised), and
effect sizes (Hedges' g on cells, difference of day means).

Speeds are compared between conditions of height x coating x chamber length
(:data:`CONDITION_KEYS`), contact-area ratios between conditions of height x coating
(:data:`RATIO_KEYS`): confocal pairs are imaged apart from the DIC time-lapses and carry no
chamber length. :func:`compare_conditions` gives one row per pair and quantity.
"""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

CONDITION_KEYS = ["chamber_height_um", "bottom_coating", "chamber_length_um"]
"""The keys of a speed condition (``compare_conditions``'s ``vx_um_per_s`` rows)."""
RATIO_KEYS = ["chamber_height_um", "bottom_coating"]
"""The keys of a contact-area-ratio condition (its ``area_ratio_bottom_over_top`` rows)."""
SPEED = "vx_um_per_s"
RATIO = "area_ratio_bottom_over_top"
P_COLUMNS = ["p_t_student_cells", "p_t_welch_cells", "p_t_day_means", "p_mixed_model_day",
             "p_ranksum_ratio_cells", "p_ranksum_ratio_day_medians"]
"""The p-value columns of :func:`compare_conditions`; each has a Holm-adjusted ``<name>_holm``."""
COMPARISON_COLUMNS = (["condition_a", "condition_b", "quantity", "n_cells_a", "n_cells_b", "n_days_a",
                       "n_days_b", "mean_vx_a_um_per_s", "mean_vx_b_um_per_s", "p_t_student_cells",
                       "p_t_welch_cells", "p_t_day_means", "p_mixed_model_day", "hedges_g_cells",
                       "diff_day_means_um_per_s", "median_ratio_a", "median_ratio_b", "p_ranksum_ratio_cells",
                       "p_ranksum_ratio_day_medians", "min_p_exact_day_medians", "mixed_model_warnings"]
                      + [c + "_holm" for c in P_COLUMNS])
"""The columns of :func:`compare_conditions` (stats.csv), in order, whatever the input."""


def summarize_conditions(cells: pd.DataFrame, *, keys: list[str] | None = None) -> pd.DataFrame:
    """Per condition: N cells, N days, mean V_x, SD, SEM, mean of day means, SEM over days;
    beside it the median contact-area ratio of the same height and coating (confocal cells are
    imaged apart from the DIC time-lapses, so they carry no chamber length)."""
    keys = [k for k in (keys or CONDITION_KEYS) if k in cells]
    rows = []
    speed = cells[cells["vx_um_per_s"].notna()] if "vx_um_per_s" in cells else cells.iloc[0:0]
    # dropna=False: cells of a condition with an unknown key (a DIC row without a chamber length)
    # form a condition of their own instead of vanishing from the table
    for cond, g in speed.groupby(keys, sort=True, dropna=False):
        cond = cond if isinstance(cond, tuple) else (cond,)
        v = g["vx_um_per_s"]
        day_means = g.groupby("day")["vx_um_per_s"].mean() if "day" in g else pd.Series(dtype=float)
        r = dict(zip(keys, cond))
        r.update(n_cells=int(v.size), n_days=int(day_means.size),
                 mean_vx_um_per_s=float(v.mean()),
                 sd_vx_um_per_s=float(v.std(ddof=1)) if v.size > 1 else np.nan,
                 sem_vx_um_per_s=float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else np.nan,
                 mean_of_day_means_vx_um_per_s=float(day_means.mean()) if day_means.size else np.nan,
                 sem_day_means_vx_um_per_s=(float(day_means.std(ddof=1) / np.sqrt(day_means.size))
                                            if day_means.size > 1 else np.nan))
        rows.append(r)
    out = pd.DataFrame(rows, columns=keys + ["n_cells", "n_days", "mean_vx_um_per_s", "sd_vx_um_per_s",
                                             "sem_vx_um_per_s", "mean_of_day_means_vx_um_per_s",
                                             "sem_day_means_vx_um_per_s"])
    if "area_ratio_bottom_over_top" in cells and cells["area_ratio_bottom_over_top"].notna().any():
        rk = [k for k in ("chamber_height_um", "bottom_coating") if k in keys]
        a = (cells.dropna(subset=["area_ratio_bottom_over_top"]).groupby(rk)["area_ratio_bottom_over_top"]
             .agg(n_area_ratio="size", median_area_ratio_bottom_over_top="median").reset_index())
        # no tracked cell at all (a confocal-only or an untrackable experiment): the ratio rows
        # still carry every speed column (NaN), so readers of conditions.csv find them
        out = out.merge(a, on=rk, how="outer") if len(out) else \
            a.reindex(columns=list(dict.fromkeys(list(out.columns) + list(a.columns))))
    return out


def summarize_days(cells: pd.DataFrame, *, keys: list[str] | None = None) -> pd.DataFrame:
    """Per condition and day: N, mean V_x, SEM (the replicate level)."""
    keys = [k for k in (keys or CONDITION_KEYS) if k in cells] + ["day"]
    g = cells.groupby(keys, sort=True, dropna=False)["vx_um_per_s"]
    out = g.agg(n_cells="size", mean_vx_um_per_s="mean", sd="std").reset_index()
    out["sem_vx_um_per_s"] = out["sd"] / np.sqrt(out["n_cells"])
    return out.drop(columns="sd")


def hedges_g(a: np.ndarray, b: np.ndarray) -> float:
    """Hedges' g: (mean_a - mean_b) / pooled SD with the small-sample correction."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, nb = a.size, b.size
    if na < 2 or nb < 2:
        return np.nan
    sp = np.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    if sp == 0:
        return np.nan
    j = 1 - 3 / (4 * (na + nb) - 9)
    return float(j * (a.mean() - b.mean()) / sp)


def holm(pvalues) -> list[float]:
    r"""Holm-Bonferroni adjusted p-values, ``statsmodels.stats.multitest.multipletests(method="holm")``.

    With the m finite p-values sorted, :math:`p_{(1)} \le \dots \le p_{(m)}`, the adjusted value is
    :math:`\tilde p_{(i)} = \min(1, \max_{j \le i} (m - j + 1) p_{(j)})`. A NaN (a test not
    computed) stays NaN and is not counted in the family m.

    Parameters
    ----------
    pvalues : sequence of float
        The family's p-values, NaN where a test has none.

    Returns
    -------
    list of float
        The adjusted p-values, in the order given.
    """
    p = np.asarray(pvalues, float)
    adj = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        adj[ok] = multipletests(p[ok], method="holm")[1]
    return adj.tolist()


def ranksum_exact_pvalue(a, b) -> float:
    """Two-sided exact Wilcoxon rank-sum (Mann-Whitney U) p-value, for small samples such as days.

    ``scipy.stats.mannwhitneyu(a, b, alternative="two-sided", method="exact")``: U is compared
    with its exact null distribution, with no correction for ties. Its smallest value is
    :func:`min_exact_ranksum_pvalue` (0.1 for 3 against 3), where the normal approximation of
    ``scipy.stats.ranksums`` gives 0.0495. NaN when either sample has fewer than 2 values.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return np.nan
    return float(sps.mannwhitneyu(a, b, alternative="two-sided", method="exact").pvalue)


def min_exact_ranksum_pvalue(n_a: int, n_b: int) -> float:
    r"""The smallest two-sided p-value an exact rank-sum test of ``n_a`` against ``n_b`` can give:
    :math:`2 / \binom{n_a + n_b}{n_a}` (complete separation), capped at 1; NaN below 2 each.

    With 3 days against 3 it is 2/20 = 0.1: no such comparison can reach p < 0.05.
    """
    if n_a < 2 or n_b < 2:
        return np.nan
    from math import comb

    return min(1.0, 2.0 / comb(int(n_a) + int(n_b), int(n_a)))


def mixed_model_fit(values, group, day) -> tuple[float, str]:
    r"""p-value of the group effect in ``value ~ group + (1 | day)`` (MixedLM, REML), and the
    warnings of the fit.

    The model is :math:`y_{ij} = \beta_0 + \beta_1 g_{ij} + u_j + \varepsilon_{ij}` with a random
    intercept :math:`u_j \sim N(0, \sigma_u^2)` per day j; the p-value is statsmodels' Wald z test
    of :math:`\beta_1 = 0`, :math:`z = \hat\beta_1 / \mathrm{SE}(\hat\beta_1)` against the normal
    distribution. With few days (3 per condition) :math:`\sigma_u^2` is poorly estimated and the
    normal reference ignores it, so the test is anticonservative: report it beside the day-level
    tests, not as the headline.

    Every warning of the fit (convergence, a boundary estimate, floating-point trouble, whatever
    the caller's numpy error settings) is caught and returned, never raised; a fit that fails
    gives NaN and says why.

    Parameters
    ----------
    values, group, day : array_like
        One entry per cell: the quantity, the group (0 or 1) and the day label.

    Returns
    -------
    p : float
        The Wald p-value, NaN when not computed (fewer than 2 days or 2 groups, or a failed fit).
    warnings : str
        The distinct warnings, ``"Category: message"`` joined by ``"; "``; empty when there were none.
    """
    import statsmodels.formula.api as smf

    df = pd.DataFrame({"value": np.asarray(values, float), "group": np.asarray(group).astype(int),
                       "day": np.asarray(day).astype(str)})
    if df["day"].nunique() < 2 or df["group"].nunique() < 2:
        return np.nan, ""
    failure = None
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="warn", under="ignore"):
        warnings.simplefilter("always")
        try:
            fit = smf.mixedlm("value ~ group", df, groups=df["day"]).fit(reml=True)
            p = float(fit.pvalues.get("group", np.nan))
        except Exception as exc:  # singular fits: report no p-value rather than a wrong one, and why
            p, failure = np.nan, f"fit failed: {type(exc).__name__}: {exc}"
    msgs = [f"{w.category.__name__}: {w.message}" for w in caught] + ([failure] if failure else [])
    msgs = list(dict.fromkeys(" ".join(str(m).split()) for m in msgs))
    return p, "; ".join(msgs)


def mixed_model_pvalue(values, group, day) -> float:
    """The p-value of :func:`mixed_model_fit` alone (its warnings dropped)."""
    return mixed_model_fit(values, group, day)[0]


def _label(keys: list[str], cond: tuple) -> str:
    return " | ".join(f"{k}={v}" for k, v in zip(keys, cond))


def _groups(cells: pd.DataFrame, keys: list[str], value: str) -> dict[tuple, pd.DataFrame]:
    """The conditions holding at least one ``value``, each with its cells that have one; a condition
    with an unknown key (NaN, e.g. a DIC row without a chamber length) is a condition of its own."""
    if value not in cells or not keys:
        return {}
    have = cells[cells[value].notna()]
    return {(c if isinstance(c, tuple) else (c,)): g
            for c, g in have.groupby(keys, sort=True, dropna=False)}


def _day_stat(g: pd.DataFrame, value: str, how: str) -> np.ndarray:
    if "day" not in g:
        return np.array([])
    return g.groupby("day")[value].agg(how).dropna().to_numpy(float)


def _speed_row(ga: pd.DataFrame, gb: pd.DataFrame) -> dict:
    va, vb = ga[SPEED].to_numpy(float), gb[SPEED].to_numpy(float)
    da, db = _day_stat(ga, SPEED, "mean"), _day_stat(gb, SPEED, "mean")
    ok = va.size > 1 and vb.size > 1
    okd = da.size > 1 and db.size > 1
    r = {"quantity": SPEED, "n_cells_a": va.size, "n_cells_b": vb.size, "n_days_a": da.size,
         "n_days_b": db.size, "mean_vx_a_um_per_s": va.mean() if va.size else np.nan,
         "mean_vx_b_um_per_s": vb.mean() if vb.size else np.nan,
         "p_t_student_cells": float(sps.ttest_ind(va, vb, equal_var=True).pvalue) if ok else np.nan,
         "p_t_welch_cells": float(sps.ttest_ind(va, vb, equal_var=False).pvalue) if ok else np.nan,
         "p_t_day_means": float(sps.ttest_ind(da, db, equal_var=False).pvalue) if okd else np.nan,
         "hedges_g_cells": hedges_g(va, vb),
         "diff_day_means_um_per_s": (da.mean() - db.mean()) if okd else np.nan,
         "p_mixed_model_day": np.nan, "mixed_model_warnings": ""}
    if ok and "day" in ga and "day" in gb:
        both = pd.concat([ga.assign(_g=0), gb.assign(_g=1)])
        r["p_mixed_model_day"], r["mixed_model_warnings"] = mixed_model_fit(
            both[SPEED].to_numpy(), both["_g"].to_numpy(), both["day"].to_numpy())
    return r


def _ratio_row(ga: pd.DataFrame, gb: pd.DataFrame) -> dict:
    ra, rb = ga[RATIO].to_numpy(float), gb[RATIO].to_numpy(float)
    ma, mb = _day_stat(ga, RATIO, "median"), _day_stat(gb, RATIO, "median")
    return {"quantity": RATIO, "n_cells_a": ra.size, "n_cells_b": rb.size, "n_days_a": ma.size,
            "n_days_b": mb.size, "median_ratio_a": float(np.median(ra)) if ra.size else np.nan,
            "median_ratio_b": float(np.median(rb)) if rb.size else np.nan,
            "p_ranksum_ratio_cells": (float(sps.ranksums(ra, rb).pvalue)
                                      if ra.size > 1 and rb.size > 1 else np.nan),
            "p_ranksum_ratio_day_medians": ranksum_exact_pvalue(ma, mb),
            "min_p_exact_day_medians": min_exact_ranksum_pvalue(ma.size, mb.size),
            "mixed_model_warnings": ""}


def compare_conditions(cells: pd.DataFrame, *, keys: list[str] | None = None,
                       pairs: list[tuple] | None = None, ratio_keys: list[str] | None = None,
                       ratio_pairs: list[tuple] | None = None) -> pd.DataFrame:
    r"""Pairwise comparisons between conditions, one row per pair and quantity (stats.csv).

    ``quantity = "vx_um_per_s"`` rows compare the speeds of two conditions of ``keys`` (default
    :data:`CONDITION_KEYS`: height x coating x chamber length; all pairs, or ``pairs``):

    - day level: Welch t-test on day means (``p_t_day_means``), ``diff_day_means_um_per_s``;
    - cell level (the paper's): Student and Welch t-tests on cells, Hedges' g;
    - ``p_mixed_model_day``: MixedLM with a random intercept per day (:func:`mixed_model_fit`,
      anticonservative with few days), its warnings in ``mixed_model_warnings``.

    ``quantity = "area_ratio_bottom_over_top"`` rows compare the contact-area ratios of two
    conditions of ``ratio_keys`` (default :data:`RATIO_KEYS`: height x coating, the confocal
    pairs carry no chamber length; all pairs, or ``ratio_pairs``):

    - day level: exact Wilcoxon rank-sum on day medians (``p_ranksum_ratio_day_medians``,
      :func:`ranksum_exact_pvalue`) and the smallest p it can give (``min_p_exact_day_medians``);
    - cell level (the paper's): ``scipy.stats.ranksums`` on cells (normal approximation of
      the rank sum W, :math:`z = (W - n_a(n_a + n_b + 1)/2) / \sqrt{n_a n_b (n_a + n_b + 1)/12}`,
      no tie correction), ``median_ratio_a/b`` over cells.

    ``n_cells_a/b`` and ``n_days_a/b`` count the cells and days with the row's quantity; the other
    quantity's columns are NaN. Each ``p_*`` column is Holm-adjusted (:func:`holm`) over the rows
    where it is defined, as ``p_*_holm``. Speed rows come first, each block in sorted order.

    Parameters
    ----------
    cells : DataFrame
        cells.csv: ``day``, the keys, ``vx_um_per_s`` and/or ``area_ratio_bottom_over_top``
        (NaN where a cell has none). Not modified.

    Returns
    -------
    DataFrame
        The columns :data:`COMPARISON_COLUMNS`, whatever the input (no rows when nothing compares).
    """
    keys = [k for k in (keys or CONDITION_KEYS) if k in cells]
    rkeys = [k for k in (ratio_keys or RATIO_KEYS) if k in cells]
    rows = []
    for quantity, ks, prs, make in ((SPEED, keys, pairs, _speed_row), (RATIO, rkeys, ratio_pairs, _ratio_row)):
        groups = _groups(cells, ks, quantity)
        for a, b in (prs or list(combinations(sorted(groups), 2))):
            ga, gb = groups.get(tuple(a)), groups.get(tuple(b))
            if ga is None or gb is None:
                continue
            rows.append({"condition_a": _label(ks, a), "condition_b": _label(ks, b), **make(ga, gb)})
    base = [c for c in COMPARISON_COLUMNS if not c.endswith("_holm")]
    out = pd.DataFrame(rows, columns=base)
    for c in base:
        if c.startswith(("n_cells", "n_days")):
            out[c] = out[c].astype(int)
        elif c not in ("condition_a", "condition_b", "quantity", "mixed_model_warnings"):
            out[c] = out[c].astype(float)
    for col in P_COLUMNS:
        out[col + "_holm"] = holm(out[col].tolist())
    return out[COMPARISON_COLUMNS]
