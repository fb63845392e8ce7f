"""The fit's speed: ``cellwet bench --suite fit`` (docs/fit.md, "Speed").

The demo-sized fit: six conditions (h = 5, 7, 10 um x PDMS, PEG bottom), the bottom adhesion of
both coatings free, the top adhesion fixed at 30 pN, both observables, at ``standard`` (the demo's
preset; 8 design points, 48 chamber runs); its data are
cells drawn about the committed model table (:data:`cellwet.synth.model_stage.BUNDLED_TABLE`,
3 days of 8 cells per condition, 8% day-level spread, a fixed seed). The fit runs twice on one
cache: cold (an empty cache: every design run is simulated, on ``jobs`` processes) and warm (every
run read from the cache: the cost of the surrogates and the sampler). Targets on 2 cores: cold
under 5 min, warm under 30 s.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.outputs import atomic_write_text, markdown_table, prepare_out_dir, provenance, releases_out_dirs
from cellwet.outputs import write_csv, write_json

TARGET_COLD_S = 300.0
TARGET_WARM_S = 30.0


def bench_config(*, quick: bool = False) -> dict:
    """The bench fit's FIT.toml document: `standard` (the demo's preset), 8 design points.

    ``quick``: `draft` (with a stated 50% model error: draft's chamber speeds are up to 2.5x off
    standard's), 4 design points and a shorter chain; a check that the suite runs."""
    return {
        "preset": "draft" if quick else "standard", "observables": ["vx_um_per_s", "contact_ratio_bottom_over_top"],
        "free": {"adhesion_pN[PDMS]": {"min": 15.0, "max": 50.0}, "adhesion_pN[PEG]": {"min": 4.0, "max": 30.0}},
        "fixed": {"adhesion_top_pN": 30.0},
        "likelihood": {"model_relative_error": 0.5} if quick else {},
        "design": {"n_points": 4 if quick else 8, "seed": 0},
        "sampler": {"n_walkers": 16, "n_steps": 600 if quick else 3000, "burn": 200 if quick else 1000, "seed": 1},
    }


def table_cells(rng: np.random.Generator, *, n_days: int = 3, cells_per_day: int = 8,
                day_sd_rel: float = 0.08, cell_sd_rel: float = 0.25) -> pd.DataFrame:
    """cells.csv rows drawn about the committed model table's six conditions (speed and contact ratio)."""
    from cellwet.synth.model_stage import read_table

    rows = []
    for m in read_table():
        ratio = m.contact_ratio_bottom_over_top
        for d in range(1, n_days + 1):
            fv, fr = 1 + day_sd_rel * rng.standard_normal(2)
            for _ in range(cells_per_day):
                rows.append(dict(day=d, chamber_height_um=m.chamber_height_um, bottom_coating=m.bottom_coating,
                                 source="dic", area_ratio_bottom_over_top=np.nan,
                                 vx_um_per_s=m.speed_um_per_s * fv * (1 + cell_sd_rel * rng.standard_normal())))
            for _ in range(cells_per_day // 2):
                rows.append(dict(day=d, chamber_height_um=m.chamber_height_um, bottom_coating=m.bottom_coating,
                                 source="confocal", vx_um_per_s=np.nan,
                                 area_ratio_bottom_over_top=ratio * fr * (1 + 0.1 * rng.standard_normal())))
    return pd.DataFrame(rows)


@releases_out_dirs
def run_fit_bench(out: str | Path, *, quick: bool = False, jobs: int = 2, force: bool = False) -> dict:
    """Time the demo-sized fit cold and warm (see the module doc); writes fit_bench.md, run.json.

    Parameters
    ----------
    out
        The output folder (its ``cache/`` holds the runs; ``analysis/cells.csv`` the data).
    quick
        4 design points and a 600-step chain: a check that the suite runs, not a measurement.
    jobs
        Processes for the design runs.
    force
        Overwrite a non-empty ``out``.

    Returns
    -------
    dict
        ``table`` (markdown), ``targets`` (one verdict line per target) and ``rows``.
    """
    from cellwet.fit import fit, parse_fit_config

    import shutil

    outp = prepare_out_dir(out, force=force)
    shutil.rmtree(outp / "cache", ignore_errors=True)  # cold means an empty cache, also with force
    ana = outp / "analysis"
    ana.mkdir(exist_ok=True)
    table_cells(np.random.default_rng(2019)).to_csv(ana / "cells.csv", index=False)
    cfg = parse_fit_config(bench_config(quick=quick), source="bench --suite fit")
    rows = []
    for phase in ("cold", "warm"):
        t0 = time.perf_counter()
        res = fit(ana, cfg, cache_dir=outp / "cache", jobs=jobs)
        wall = time.perf_counter() - t0
        s = res.summary.set_index("parameter")
        rows.append(dict(phase=phase, wall_s=wall, design_s=res.info["timings_s"]["first_design"],
                         n_runs=res.info["design"]["n_runs"], n_runs_used=res.info["design"]["n_runs_used"],
                         pdms_median_pN=s.loc["adhesion_pN[PDMS]", "median"],
                         peg_median_pN=s.loc["adhesion_pN[PEG]", "median"]))
        print(f"{phase}: {wall:.1f} s ({rows[-1]['n_runs']} runs, design {rows[-1]['design_s']:.1f} s)", flush=True)
    df = pd.DataFrame(rows)
    write_csv(outp / "fit_bench.csv", df)
    table = markdown_table(df, {"phase": "{phase}", "wall (s)": "{wall_s:.1f}", "design runs (s)": "{design_s:.1f}",
                                "runs": "{n_runs}", "used": "{n_runs_used}",
                                "PDMS median (pN)": "{pdms_median_pN:.2f}", "PEG median (pN)": "{peg_median_pN:.2f}"})
    cold, warm = df["wall_s"].tolist()
    label = " (quick: not a measurement of the targets)" if quick else ""
    targets = [f"cold {cold:.1f} s against {TARGET_COLD_S:g} s{label}: "
               f"{'met' if cold < TARGET_COLD_S else 'NOT met'}",
               f"warm {warm:.1f} s against {TARGET_WARM_S:g} s{label}: {'met' if warm < TARGET_WARM_S else 'NOT met'}"]
    atomic_write_text(outp / "fit_bench.md", f"# cellwet bench --suite fit{' --quick' if quick else ''}\n\n"
                      f"Demo-sized fit (6 conditions, 2 coatings free, {cfg.preset}, {jobs} job(s)).\n\n{table}\n\n- "
                      + "\n- ".join(targets) + "\n")
    write_json(outp / "run.json", provenance(command="bench --suite fit", quick=quick, jobs=jobs,
                                             config=bench_config(quick=quick), rows=rows))
    return {"table": table, "targets": targets, "rows": rows}


def render_experiment(out: str | Path, adhesions_pN: dict, *, cache_dir: str | Path, preset: str = "standard",
                      top_pN: float = 30.0, seed: int = 2019, jobs: int = 2, force: bool = False) -> dict:
    """A small synthetic experiment (``cellwet synth --small``'s layout) rendered at other adhesions.

    ``cellwet synth`` maps a coating to the demo's adhesion (PDMS 30, PEG 10 pN); this runs one
    chamber per height and coating at ``adhesions_pN`` (``{"PDMS": 40.0, "PEG": 20.0}``) through the
    sweep cache and renders the experiment from those runs, with its truth in ``out/truth``.

    Returns
    -------
    dict
        ``write_experiment``'s result plus ``conditions`` (the model conditions rendered).
    """
    from cellwet.sim.sweep import run_sweep, spec
    from cellwet.synth.experiment import SynthConfig, write_experiment
    from cellwet.synth.model_stage import conditions_from_results

    cfg = SynthConfig.small()
    specs = [spec("chamber", preset, {"chamber_height_um": float(h), "bottom_coating": c},
                  chamber_height_um=float(h), adhesion_pN=float(adhesions_pN[c]), adhesion_top_pN=float(top_pN))
             for h in cfg.heights_um for c in cfg.coatings]
    results = run_sweep(specs, Path(cache_dir), jobs=jobs, progress=False)
    model = conditions_from_results(specs, results)
    res = write_experiment(out, cfg, seed=seed, model=model, force=force)
    return {**res, "conditions": model}
