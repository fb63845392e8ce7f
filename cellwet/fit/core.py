"""The fit: data -> design runs -> surrogates -> posterior -> summaries (pure functions, DataFrames).

:func:`fit` is the whole chain; the steps (:func:`run_design`, :func:`build_surrogates`,
:func:`log_posterior`, :func:`sample_posterior`, :func:`summarise`) are separate so that a study
can reuse one design and its surrogates over many data sets (the coverage study).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sstats

from cellwet import CellwetError
from cellwet.analysis.provenance import sha256_file
from cellwet.fit.config import FitConfig, check_against_data, read_fit_config
from cellwet.fit.design import latin_hypercube, refinement_box
from cellwet.fit.likelihood import condition_data, log_likelihood_terms, read_cells, total_sd
from cellwet.fit.sampler import run_emcee
from cellwet.fit.surrogate import Surrogate, fit_surrogate

DESIGN_STATUS_USED = "used"
# the design table's column of each observable: the model's V_x is its crawling speed (the cell
# moves along +x, up the chamber, as the experiment's V_x is measured)
MODEL_COLUMN = {"vx_um_per_s": "speed_um_per_s", "contact_ratio_bottom_over_top": "contact_ratio_bottom_over_top"}


@dataclass
class FitResult:
    """What :func:`fit` returns: DataFrames plus the diagnostics dict (fit.json's content)."""

    config: FitConfig
    data: pd.DataFrame          # per condition and observable: mean of day values, SEM over days
    design: pd.DataFrame        # every run: parameters, values, status (used / not steady / failed ...)
    posterior: pd.DataFrame     # samples: one column per free parameter, log_posterior, walker, step
    summary: pd.DataFrame       # per parameter: median, 95% interval, prior width, identification
    predictive: pd.DataFrame    # per condition and observable: data vs the model's band, residual
    correlations: pd.DataFrame  # posterior correlation matrix
    info: dict = field(default_factory=dict)
    surrogates: dict = field(default_factory=dict, repr=False)


def inputs_for(cfg: FitConfig, coating: str) -> list[str]:
    """The free parameters a condition with this bottom coating depends on (in config order)."""
    return [p.name for p in cfg.free if p.coating is None or p.coating == coating]


def condition_point(cfg: FitConfig, theta: dict, height_um: float, coating: str) -> dict:
    """The chamber scene's settings for one condition at free-parameter values ``theta``."""
    point = {k: v for k, v in cfg.fixed.items() if not k.startswith("adhesion_pN[")}
    bottom = f"adhesion_pN[{coating}]"
    point["adhesion_pN"] = float(theta[bottom]) if bottom in theta else float(cfg.fixed[bottom])
    for p in cfg.free:
        if p.coating is None:
            point[p.name] = float(theta[p.name])
    point["chamber_height_um"] = float(height_um)
    return point


def _run_status(r: dict) -> tuple[str, float, float]:
    """(status, speed, contact ratio) of one run: used, or why it is excluded."""
    if r.get("error"):
        return f"failed: {' '.join(str(r['error']).split())[:160]}", np.nan, np.nan
    v = r.get("speed_um_per_s")
    if v is None or not np.isfinite(v):
        return "failed: no speed", np.nan, np.nan
    lb, lt = r.get("contact_length_bottom_um"), r.get("contact_length_top_um")
    ratio = lb / lt if lb is not None and lt else np.nan
    if not r.get("steady"):
        why = " ".join(str(r.get("stop_reason", "")).split())[:160]
        return f"not steady: {why}" if why else "not steady", float(v), ratio
    return DESIGN_STATUS_USED, float(v), ratio


def run_design(cfg: FitConfig, conditions, thetas: np.ndarray, forward, *, batch: int = 0,
               first_index: int = 0) -> pd.DataFrame:
    """Run the forward model at each design point for each condition; one row per run, with its
    status: ``used``, ``not steady: ...`` or ``failed: ...`` (excluded runs stay in the table)."""
    names = cfg.names
    points, meta = [], []
    for i, th in enumerate(np.atleast_2d(thetas)):
        theta = dict(zip(names, th))
        for h, c in conditions:
            points.append(condition_point(cfg, theta, h, c))
            meta.append(dict(design_index=first_index + i, batch=batch, chamber_height_um=float(h),
                             bottom_coating=c, **{n: float(v) for n, v in theta.items()}))
    results = forward(points)
    rows = []
    for m, r in zip(meta, results):
        status, v, ratio = _run_status(r)
        rows.append(dict(**m, speed_um_per_s=v, contact_ratio_bottom_over_top=ratio,
                         steady=bool(r.get("steady")), status=status,
                         stop_reason=str(r.get("stop_reason", "")), cache_key=str(r.get("cache_key", "")),
                         wall_s=float(r.get("wall_s", 0.0) or 0.0)))
    return pd.DataFrame(rows)


def build_surrogates(cfg: FitConfig, data: pd.DataFrame, design: pd.DataFrame, rng: np.random.Generator
                     ) -> tuple[dict, list[dict]]:
    """One surrogate per (height, coating, observable) of ``data`` from the design's used runs.

    Returns (surrogates keyed by (height, coating, observable), the data rows left out because no
    usable run covers them)."""
    bounds = {p.name: (p.min, p.max) for p in cfg.free}
    out, dropped = {}, []
    for _, row in data.iterrows():
        h, c, obs = row["chamber_height_um"], row["bottom_coating"], row["observable"]
        runs = design[(design["chamber_height_um"] == h) & (design["bottom_coating"] == c)
                      & (design["status"] == DESIGN_STATUS_USED)]
        runs = runs[np.isfinite(runs[MODEL_COLUMN[obs]].to_numpy(float))]
        if len(runs) < 3:
            dropped.append(dict(chamber_height_um=h, bottom_coating=c, observable=obs,
                                reason=f"{len(runs)} usable design run(s) (< 3)"))
            continue
        inputs = inputs_for(cfg, c)
        lo = np.array([bounds[n][0] for n in inputs])
        hi = np.array([bounds[n][1] for n in inputs])
        out[(h, c, obs)] = fit_surrogate(runs[inputs].to_numpy(float), runs[MODEL_COLUMN[obs]].to_numpy(float), lo, hi,
                                         inputs, rng=rng)
    return out, dropped


def log_prior(cfg: FitConfig, theta: np.ndarray) -> np.ndarray:
    """log prior (n,) up to a constant: uniform in the bounds, or a normal truncated to them; -inf outside."""
    theta = np.atleast_2d(theta)
    lp = np.zeros(len(theta))
    for j, p in enumerate(cfg.free):
        x = theta[:, j]
        lp = np.where((x < p.min) | (x > p.max), -np.inf, lp)
        if p.prior == "normal":
            lp = lp - 0.5 * ((x - p.mean) / p.sd) ** 2
    return lp


def prior_draws(cfg: FitConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    cols = []
    for p in cfg.free:
        if p.prior == "normal":
            a, b = (p.min - p.mean) / p.sd, (p.max - p.mean) / p.sd
            cols.append(sstats.truncnorm.rvs(a, b, loc=p.mean, scale=p.sd, size=n, random_state=rng))
        else:
            cols.append(rng.uniform(p.min, p.max, n))
    return np.column_stack(cols)


def prior_interval(p) -> tuple[float, float]:
    """The prior's central 95% interval."""
    if p.prior == "normal":
        a, b = (p.min - p.mean) / p.sd, (p.max - p.mean) / p.sd
        lo, hi = sstats.truncnorm.ppf([0.025, 0.975], a, b, loc=p.mean, scale=p.sd)
        return float(lo), float(hi)
    w = p.max - p.min
    return p.min + 0.025 * w, p.max - 0.025 * w


def model_values(cfg: FitConfig, data: pd.DataFrame, surrogates: dict, theta: np.ndarray) -> np.ndarray:
    """The surrogates' values (n x n_data) at ``theta`` (n x d), data rows in order."""
    return _model_values(_wiring(cfg, data, surrogates), theta)


def _wiring(cfg: FitConfig, data: pd.DataFrame, surrogates: dict) -> list[tuple[Surrogate, list[int]]]:
    """Each data row's surrogate and the columns of theta it takes."""
    col = {n: j for j, n in enumerate(cfg.names)}
    out = []
    for _, row in data.iterrows():
        s = surrogates[(row["chamber_height_um"], row["bottom_coating"], row["observable"])]
        out.append((s, [col[n] for n in s.inputs]))
    return out


def _model_values(wiring, theta) -> np.ndarray:
    theta = np.atleast_2d(theta)
    out = np.empty((len(theta), len(wiring)))
    for i, (s, cols) in enumerate(wiring):
        out[:, i] = s.predict(theta[:, cols])
    return out


def log_posterior(cfg: FitConfig, data: pd.DataFrame, surrogates: dict):
    """The vectorised log posterior (n, d) -> (n,): :func:`log_prior` plus the likelihood of
    :mod:`cellwet.fit.likelihood` with the surrogates' LOO errors as extra variance."""
    y = data["mean"].to_numpy(float)
    sem = data["sem"].to_numpy(float)
    nd = data["n_days"].to_numpy(float)
    loo = np.array([surrogates[(r["chamber_height_um"], r["bottom_coating"], r["observable"])].loo_rmse
                    for _, r in data.iterrows()])
    wiring = _wiring(cfg, data, surrogates)

    def logp(theta):
        theta = np.atleast_2d(theta)
        lp = log_prior(cfg, theta)
        ok = np.isfinite(lp)
        if ok.any():
            m = _model_values(wiring, theta[ok])
            sd = total_sd(m, sem, model_relative_error=cfg.model_relative_error, loo_rmse=loo,
                          discrepancy_relative=cfg.discrepancy_relative)
            ll = log_likelihood_terms(y, m, sd, nd, form=cfg.likelihood_form).sum(axis=1)
            lp[ok] = lp[ok] + ll
        return lp

    return logp


def sample_posterior(cfg: FitConfig, data: pd.DataFrame, surrogates: dict, rng: np.random.Generator):
    """(samples n x d, their log posterior, diagnostics) by emcee from prior draws."""
    logp = log_posterior(cfg, data, surrogates)
    init = prior_draws(cfg, cfg.n_walkers, rng)
    chain, lp, diag = run_emcee(logp, init, n_steps=cfg.n_steps, burn=cfg.burn, thin=cfg.thin, rng=rng)
    n_keep, n_w, d = chain.shape
    steps = np.repeat(np.arange(n_keep) * cfg.thin + cfg.burn, n_w)
    walkers = np.tile(np.arange(n_w), n_keep)
    return chain.reshape(-1, d), lp.reshape(-1), diag, walkers, steps


def summarise(cfg: FitConfig, samples: np.ndarray, diag: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per-parameter summary (median, 95% interval, prior width, identification) and correlations."""
    rows = []
    for j, p in enumerate(cfg.free):
        x = samples[:, j]
        q = np.quantile(x, [0.025, 0.5, 0.975])
        plo, phi = prior_interval(p)
        ratio = (q[2] - q[0]) / (phi - plo)
        ident = ("identified" if ratio < 0.5 else "weakly identified" if ratio < 0.9
                 else "not identified (prior-dominated)")
        rows.append(dict(parameter=p.name, median=q[1], q2_5=q[0], q97_5=q[2], mean=float(x.mean()),
                         sd=float(x.std(ddof=1)), prior=p.prior, min=p.min, max=p.max, prior_q2_5=plo,
                         prior_q97_5=phi, width_ratio_posterior_over_prior=ratio, identification=ident,
                         autocorr_time_steps=diag["autocorr_time_steps"][j],
                         effective_sample_size=diag["effective_sample_size"][j]))
    corr = np.atleast_2d(np.corrcoef(samples.T)) if samples.shape[1] > 1 else np.ones((1, 1))
    return pd.DataFrame(rows), pd.DataFrame(corr, index=cfg.names, columns=cfg.names)


def predictive_table(cfg: FitConfig, data: pd.DataFrame, surrogates: dict, samples: np.ndarray,
                     rng: np.random.Generator, *, n_draws: int = 2000) -> pd.DataFrame:
    """Per condition and observable: the datum, the model's 95% band over the posterior, and the
    standardised residual (y - m) / sigma at the posterior median."""
    idx = rng.choice(len(samples), size=min(n_draws, len(samples)), replace=False)
    m = model_values(cfg, data, surrogates, samples[idx])
    med = np.median(samples, axis=0)
    m_med = model_values(cfg, data, surrogates, med)[0]
    loo = np.array([surrogates[(r["chamber_height_um"], r["bottom_coating"], r["observable"])].loo_rmse
                    for _, r in data.iterrows()])
    sd = total_sd(m_med, data["sem"].to_numpy(float), model_relative_error=cfg.model_relative_error,
                  loo_rmse=loo, discrepancy_relative=cfg.discrepancy_relative)
    out = data[["chamber_height_um", "bottom_coating", "observable", "n_days", "n_cells", "mean", "sem"]].copy()
    out = out.rename(columns={"mean": "data_mean", "sem": "data_sem"})
    out["model_at_median"] = m_med
    out["model_q2_5"], out["model_median"], out["model_q97_5"] = np.quantile(m, [0.025, 0.5, 0.975], axis=0)
    out["surrogate_loo_rmse"] = loo
    out["total_sd"] = sd
    out["standardised_residual"] = (out["data_mean"] - m_med) / sd
    return out.reset_index(drop=True)


def _surrogate_table(surrogates: dict) -> list[dict]:
    return [dict(chamber_height_um=h, bottom_coating=c, observable=o, **s.summary())
            for (h, c, o), s in surrogates.items()]


def fit_data(cfg: FitConfig, data: pd.DataFrame, forward, *, excluded=(), design_rng=None,
             sampler_rng=None) -> FitResult:
    """The fit on a prepared data table (:func:`cellwet.fit.likelihood.condition_data`)."""
    t0 = time.perf_counter()
    design_rng = design_rng or np.random.default_rng(cfg.design_seed)
    sampler_rng = sampler_rng or np.random.default_rng(cfg.sampler_seed)
    if data.empty:
        raise CellwetError(f"{cfg.source}: no condition has data on min_days = {cfg.min_days} or more days "
                           "for the observables; nothing to fit")
    conditions = sorted({(r["chamber_height_um"], r["bottom_coating"]) for _, r in data.iterrows()})
    lo = np.array([p.min for p in cfg.free])
    hi = np.array([p.max for p in cfg.free])
    design = run_design(cfg, conditions, latin_hypercube(lo, hi, cfg.n_design, design_rng), forward, batch=0)
    t_design = time.perf_counter() - t0
    surrogates, dropped = build_surrogates(cfg, data, design, design_rng)
    used = _keep(data, surrogates)
    if used.empty:
        raise CellwetError(f"{cfg.source}: no condition has enough usable (steady, finished) design runs; "
                           "see design.csv")
    samples, lp, diag, walkers, steps = sample_posterior(cfg, used, surrogates, sampler_rng)
    batches = [dict(batch=0, n_points=cfg.n_design, box_min=lo.tolist(), box_max=hi.tolist())]
    if cfg.n_refine:
        blo, bhi = refinement_box(samples, lo, hi)
        more = run_design(cfg, conditions, latin_hypercube(blo, bhi, cfg.n_refine, design_rng), forward,
                          batch=1, first_index=cfg.n_design)
        design = pd.concat([design, more], ignore_index=True)
        batches.append(dict(batch=1, n_points=cfg.n_refine, box_min=blo.tolist(), box_max=bhi.tolist()))
        surrogates, dropped = build_surrogates(cfg, data, design, design_rng)
        used = _keep(data, surrogates)
        samples, lp, diag, walkers, steps = sample_posterior(cfg, used, surrogates, sampler_rng)
    t_total = time.perf_counter() - t0
    summary, corr = summarise(cfg, samples, diag)
    pred = predictive_table(cfg, used, surrogates, samples, sampler_rng)
    posterior = pd.DataFrame(samples, columns=list(cfg.names))
    posterior["log_posterior"] = lp
    posterior["walker"] = walkers
    posterior["step"] = steps
    n_runs = len(design)
    info = dict(
        parameters={r["parameter"]: dict(median=r["median"], q2_5=r["q2_5"], q97_5=r["q97_5"],
                                         identification=r["identification"],
                                         width_ratio_posterior_over_prior=r["width_ratio_posterior_over_prior"])
                    for _, r in summary.iterrows()},
        correlations=corr.to_dict(),
        diagnostics=diag,
        design=dict(n_points=cfg.n_design + cfg.n_refine, batches=batches, n_runs=n_runs,
                    n_runs_used=int((design["status"] == DESIGN_STATUS_USED).sum()),
                    n_runs_excluded=int((design["status"] != DESIGN_STATUS_USED).sum()),
                    excluded_runs=design.loc[design["status"] != DESIGN_STATUS_USED,
                                             ["design_index", "chamber_height_um", "bottom_coating", "status"]
                                             ].to_dict("records"),
                    refinement="done" if cfg.n_refine else "not requested (design.refine_points = 0)"),
        surrogates=_surrogate_table(surrogates),
        likelihood=dict(form=cfg.likelihood_form, model_relative_error=cfg.model_relative_error,
                        model_relative_error_source=cfg.model_relative_error_source,
                        model_relative_error_applies_to="speed and contact ratio (the ratio's is assumed "
                                                        "equal to the speed's: not measured)",
                        discrepancy_relative=cfg.discrepancy_relative, min_days=cfg.min_days,
                        replicates="days (mean of day means / of day medians, SEM over days)"),
        excluded_data=list(excluded) + dropped,
        n_conditions=len({(r["chamber_height_um"], r["bottom_coating"]) for _, r in used.iterrows()}),
        max_abs_standardised_residual=float(np.abs(pred["standardised_residual"]).max()),
        timings_s=dict(first_design=t_design, total=t_total),
        forward=getattr(forward, "describe", lambda: dict(kind=type(forward).__name__))(),
    )
    return FitResult(cfg, used, design, posterior, summary, pred, corr, info, surrogates)


def _keep(data: pd.DataFrame, surrogates: dict) -> pd.DataFrame:
    keep = [(r["chamber_height_um"], r["bottom_coating"], r["observable"]) in surrogates for _, r in data.iterrows()]
    return data[np.array(keep, bool)].reset_index(drop=True)


def fit(analysis_dir: str | Path, config, *, forward=None, cache_dir: str | Path | None = None, jobs: int = 1,
        scheduler=None, progress: bool = False) -> FitResult:
    """Fit the chamber model to a ``cellwet analyze`` folder.

    Parameters
    ----------
    analysis_dir
        A ``cellwet analyze`` output folder (its ``cells.csv``).
    config
        A FIT.toml path or a :class:`~cellwet.fit.config.FitConfig`.
    forward
        The forward model (:mod:`cellwet.fit.forward`); default the chamber simulation at the
        config's preset, cached in ``cache_dir`` (required then), on ``jobs`` processes or a Dask
        ``scheduler``.

    Returns
    -------
    FitResult
        DataFrames (data, design, posterior, summary, predictive, correlations) and ``info``.
    """
    from cellwet.fit.forward import SweepForward

    cfg = config if isinstance(config, FitConfig) else read_fit_config(config)
    cells = read_cells(analysis_dir, cfg.observables, source=cfg.source)
    data, excluded = condition_data(cells, cfg.observables, min_days=cfg.min_days)
    check_against_data(cfg, cells["bottom_coating"].unique())
    if forward is None:
        if cache_dir is None:
            raise CellwetError("fit: a cache folder for the chamber runs is needed (cache_dir)")
        forward = SweepForward(cfg.preset, cache_dir, jobs=jobs, scheduler=scheduler, progress=progress)
    res = fit_data(cfg, data, forward, excluded=excluded)
    res.info["inputs"] = dict(analysis_dir=str(Path(analysis_dir).resolve()),
                              cells_csv_sha256=sha256_file(Path(analysis_dir) / "cells.csv"),
                              config=cfg.source, config_sha256=cfg.sha256)
    return res
