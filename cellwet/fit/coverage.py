"""The coverage study: how often the fit's 95% intervals hold the truth, on the analytic model or on
a GP emulator of real chamber runs (:func:`surrogate_coverage_study`).

One design and its surrogates (they do not depend on the data) serve ``n_replicates`` synthetic
data sets drawn from the forward model at the truth with day-level noise (each condition's day
means scatter by ``day_sd_rel`` of the model value, cells about them by ``cell_sd_rel``); each is
sampled by emcee and its per-parameter 95% intervals checked. Used by the slow test and
``python3 -m cellwet.fit.coverage`` (prints the number)."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from cellwet.fit.config import FitConfig
from cellwet.fit.core import build_surrogates, run_design, sample_posterior
from cellwet.fit.design import latin_hypercube
from cellwet.fit.likelihood import condition_data


def draw_cells(forward, truth: dict, conditions, rng: np.random.Generator, *, n_days: int = 3,
               cells_per_day: int = 8, day_sd_rel: float = 0.05, cell_sd_rel: float = 0.2) -> pd.DataFrame:
    """A synthetic cells.csv: per condition and day one day factor, per cell one cell factor."""
    rows = []
    for h, c in conditions:
        r = forward([dict(chamber_height_um=h, adhesion_pN=truth[f"adhesion_pN[{c}]"],
                          adhesion_top_pN=truth["adhesion_top_pN"])])[0]
        v, ratio = r["speed_um_per_s"], r["contact_length_bottom_um"] / r["contact_length_top_um"]
        for d in range(1, n_days + 1):
            fv, fr = 1 + day_sd_rel * rng.standard_normal(2)
            for _ in range(cells_per_day):
                rows.append(dict(day=d, chamber_height_um=h, bottom_coating=c,
                                 vx_um_per_s=v * fv * (1 + cell_sd_rel * rng.standard_normal()),
                                 area_ratio_bottom_over_top=np.nan))
            for _ in range(max(1, cells_per_day // 2)):
                rows.append(dict(day=d, chamber_height_um=h, bottom_coating=c, vx_um_per_s=np.nan,
                                 area_ratio_bottom_over_top=ratio * fr * (1 + 0.5 * cell_sd_rel
                                                                           * rng.standard_normal())))
    return pd.DataFrame(rows)


def coverage_study(cfg: FitConfig, forward, truth: dict, conditions, *, n_replicates: int = 20, seed: int = 0,
                   **draw) -> dict:
    """Coverage of the 95% intervals over ``n_replicates`` data sets (per parameter and overall)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    lo = np.array([p.min for p in cfg.free])
    hi = np.array([p.max for p in cfg.free])
    design = run_design(cfg, conditions, latin_hypercube(lo, hi, cfg.n_design, rng), forward)
    hits = np.zeros((n_replicates, len(cfg.free)), bool)
    widths = np.zeros((n_replicates, len(cfg.free)))
    surrogates = None
    for k in range(n_replicates):
        cells = draw_cells(forward, truth, conditions, rng, **draw)
        data, _ = condition_data(cells, cfg.observables, min_days=cfg.min_days)
        if surrogates is None:
            surrogates, _ = build_surrogates(cfg, data, design, rng)
        samples, *_ = sample_posterior(cfg, data, surrogates, rng)
        q = np.quantile(samples, [0.025, 0.975], axis=0)
        tv = np.array([truth[n] for n in cfg.names])
        hits[k] = (q[0] < tv) & (tv < q[1])
        widths[k] = q[1] - q[0]
    return dict(n_replicates=n_replicates, coverage_per_parameter=dict(zip(cfg.names, hits.mean(axis=0).tolist())),
                coverage=float(hits.mean()), mean_interval_width=dict(zip(cfg.names, widths.mean(axis=0).tolist())),
                wall_s=time.perf_counter() - t0)


def surrogate_coverage_study(cfg: FitConfig, design: pd.DataFrame, truth: dict, conditions, *,
                             n_replicates: int = 24, seed: int = 0, **draw) -> dict:
    """The coverage study on replicate experiments drawn from real chamber runs.

    Parameters
    ----------
    cfg
        The fit's configuration (its design size and sampler; set ``model_relative_error`` to 0:
        the data are drawn from the emulator itself, so the model has no error of its own here).
    design
        A fit's ``design`` table of real runs (e.g. ``FitResult.design`` of a fit on `standard`
        chamber runs, or a cached design): a GP emulator of them per chamber height
        (:func:`cellwet.fit.forward.surrogate_forward`, on the bottom adhesion) is the forward model
        the replicates are drawn from, so they carry the real model's non-linear response.
    truth
        The parameters the replicates are drawn at (``adhesion_pN[COATING]``, ``adhesion_top_pN``).
    conditions
        (height, coating) pairs.
    n_replicates, seed, draw
        As :func:`coverage_study` (one design and its surrogates serve every replicate).

    Returns
    -------
    dict
        :func:`coverage_study`'s result, with the emulator's description under ``forward``.
    """
    from cellwet.fit.forward import design_runs, surrogate_forward

    em = surrogate_forward(design_runs(design), rng=np.random.default_rng(seed))
    out = coverage_study(cfg, em, truth, conditions, n_replicates=n_replicates, seed=seed, **draw)
    return {**out, "forward": em.describe()}


def main() -> None:  # pragma: no cover - a script
    from cellwet.fit.config import parse_fit_config
    from cellwet.fit.forward import analytic_forward

    cfg = parse_fit_config({
        "observables": ["vx_um_per_s", "contact_ratio_bottom_over_top"],
        "free": {"adhesion_pN[PDMS]": {"min": 10.0, "max": 50.0}, "adhesion_pN[PEG]": {"min": 2.0, "max": 30.0},
                 "adhesion_top_pN": {"min": 10.0, "max": 50.0}},
        "likelihood": {"model_relative_error": 0.0}, "design": {"n_points": 30},
        "sampler": {"n_walkers": 24, "n_steps": 1500, "burn": 500}}, source="coverage study")
    truth = {"adhesion_pN[PDMS]": 30.0, "adhesion_pN[PEG]": 10.0, "adhesion_top_pN": 30.0}
    conditions = [(h, c) for h in (5.0, 10.0) for c in ("PDMS", "PEG")]
    r = coverage_study(cfg, analytic_forward(), truth, conditions, n_replicates=40)
    print(f"coverage of the 95% intervals over {r['n_replicates']} data sets: {100 * r['coverage']:.1f}% "
          f"({', '.join(f'{n} {100 * v:.0f}%' for n, v in r['coverage_per_parameter'].items())}); "
          f"{r['wall_s']:.0f} s")


if __name__ == "__main__":  # pragma: no cover
    main()
