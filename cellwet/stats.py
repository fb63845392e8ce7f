"""Statistics per condition: summaries, the paper's cell-level tests and replicate-level tests.

Cell level (the paper): unpaired t-test on V_x (Student and Welch, labelled) and the Wilcoxon
rank-sum test on contact-area ratios. Counting cells as independent samples inflates false
positives when days differ (Lord et al. 2020, SuperPlots), so beside them: a t-test on day means,
a linear mixed model with day as a random intercept (statsmodels MixedLM), Holm correction over
the family of comparisons, and effect sizes (Hedges' g on cells, difference of day means).
"""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import stats as sps

CONDITION_KEYS = ["chamber_height_um", "bottom_coating", "chamber_length_um"]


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


def holm(pvalues: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (NaN kept as NaN)."""
    p = np.asarray(pvalues, float)
    ok = np.isfinite(p)
    idx = np.argsort(np.where(ok, p, np.inf))
    m = int(ok.sum())
    adj = np.full(p.shape, np.nan)
    running = 0.0
    for rank, i in enumerate(idx[:m]):
        running = max(running, (m - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj.tolist()


def mixed_model_pvalue(values: np.ndarray, group: np.ndarray, day: np.ndarray) -> float:
    """p-value of the group effect in ``value ~ group + (1 | day)`` (MixedLM, REML)."""
    import statsmodels.formula.api as smf

    df = pd.DataFrame({"value": values, "group": group.astype(int), "day": day.astype(str)})
    if df["day"].nunique() < 2 or df["group"].nunique() < 2:
        return np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fit = smf.mixedlm("value ~ group", df, groups=df["day"]).fit(reml=True)
            return float(fit.pvalues.get("group", np.nan))
        except Exception:  # singular fits: report no p-value rather than a wrong one
            return np.nan


def compare_conditions(cells: pd.DataFrame, *, keys: list[str] | None = None,
                       pairs: list[tuple] | None = None) -> pd.DataFrame:
    """All pairwise comparisons between conditions (or the given pairs).

    Per pair and quantity: ``vx_um_per_s`` gets Student and Welch t-tests on cells, a t-test on
    day means, a mixed model with day as random effect, Hedges' g; the area ratio gets the
    Wilcoxon rank-sum test on cells and on day medians. ``p_holm`` adjusts each test column over
    the family of pairs.
    """
    keys = [k for k in (keys or CONDITION_KEYS) if k in cells]
    # a condition with an unknown key (NaN, e.g. no chamber length) is kept when it holds speeds
    # (DIC cells), as before it is not when it holds only confocal cells (which carry no length)
    groups = {(c if isinstance(c, tuple) else (c,)): g
              for c, g in cells.groupby(keys, sort=True, dropna=False)
              if not pd.isna(list(c if isinstance(c, tuple) else (c,))).any()
              or ("vx_um_per_s" in g and g["vx_um_per_s"].notna().any())}
    pairs = pairs or list(combinations(sorted(groups), 2))
    rows = []
    for a, b in pairs:
        ga, gb = groups.get(tuple(a)), groups.get(tuple(b))
        if ga is None or gb is None:
            continue
        va, vb = ga["vx_um_per_s"].dropna().to_numpy(), gb["vx_um_per_s"].dropna().to_numpy()
        da = ga.groupby("day")["vx_um_per_s"].mean().dropna().to_numpy()
        db = gb.groupby("day")["vx_um_per_s"].mean().dropna().to_numpy()
        r = {"condition_a": " | ".join(f"{k}={v}" for k, v in zip(keys, a)),
             "condition_b": " | ".join(f"{k}={v}" for k, v in zip(keys, b)),
             "n_cells_a": va.size, "n_cells_b": vb.size, "n_days_a": da.size, "n_days_b": db.size,
             "mean_vx_a_um_per_s": va.mean() if va.size else np.nan,
             "mean_vx_b_um_per_s": vb.mean() if vb.size else np.nan}
        ok = va.size > 1 and vb.size > 1
        r["p_t_student_cells"] = float(sps.ttest_ind(va, vb, equal_var=True).pvalue) if ok else np.nan
        r["p_t_welch_cells"] = float(sps.ttest_ind(va, vb, equal_var=False).pvalue) if ok else np.nan
        okd = da.size > 1 and db.size > 1
        r["p_t_day_means"] = float(sps.ttest_ind(da, db, equal_var=False).pvalue) if okd else np.nan
        both = pd.concat([ga.assign(_g=0), gb.assign(_g=1)]).dropna(subset=["vx_um_per_s"])
        r["p_mixed_model_day"] = (mixed_model_pvalue(both["vx_um_per_s"].to_numpy(),
                                                     both["_g"].to_numpy(), both["day"].to_numpy())
                                  if ok else np.nan)
        r["hedges_g_cells"] = hedges_g(va, vb)
        r["diff_day_means_um_per_s"] = (da.mean() - db.mean()) if okd else np.nan
        if "area_ratio_bottom_over_top" in cells:
            ra = ga["area_ratio_bottom_over_top"].dropna().to_numpy()
            rb = gb["area_ratio_bottom_over_top"].dropna().to_numpy()
            r["median_ratio_a"] = float(np.median(ra)) if ra.size else np.nan
            r["median_ratio_b"] = float(np.median(rb)) if rb.size else np.nan
            r["p_ranksum_ratio_cells"] = (float(sps.ranksums(ra, rb).pvalue)
                                          if ra.size > 1 and rb.size > 1 else np.nan)
            ma = ga.groupby("day")["area_ratio_bottom_over_top"].median().dropna().to_numpy()
            mb = gb.groupby("day")["area_ratio_bottom_over_top"].median().dropna().to_numpy()
            r["p_ranksum_ratio_day_medians"] = (float(sps.ranksums(ma, mb).pvalue)
                                                if ma.size > 1 and mb.size > 1 else np.nan)
        rows.append(r)
    out = pd.DataFrame(rows)
    for col in [c for c in out.columns if c.startswith("p_")]:
        out[col + "_holm"] = holm(out[col].tolist())
    return out
