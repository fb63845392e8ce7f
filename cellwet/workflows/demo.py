"""``cellwet demo``: the whole chain on the bundled synthetic experiment.

model stage (one chamber simulation per height and coating) -> synthetic experiment rendered
from those runs (byte-identical to the checksums in ``synthetic_data/`` when the runs reproduce the
committed model table) -> analysis -> statistics -> model-vs-experiment comparison (the same runs)
-> the closed loop (recovered vs model speed and contact ratio) -> one report page.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.outputs import atomic_write_text, markdown_table, prepare_out_dir, releases_out_dirs, write_csv
from cellwet.report.compare import compare
from cellwet.sim.sweep import run_sweep
from cellwet.synth.evaluate import closed_loop, evaluate_recovery, recovery_section
from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.synth.model_stage import (BUNDLED_TABLE, conditions_from_results, model_specs, read_table,
                                       table_differences, write_table)
from cellwet.workflows.analyze import analyze_manifest
from cellwet.workflows.predictions import predictions_table

BUNDLED_SEED = 2019
SUMS = Path(__file__).resolve().parents[2] / "synthetic_data" / "SHA256SUMS"


def bundle_check(experiment: Path, sums: Path = SUMS) -> str:
    """One sentence: whether ``experiment`` matches the bundle's checksums (``sums``)."""
    if not sums.is_file():
        return f"The bundle's checksums ({sums}) are not in this installation; not compared."
    expected = dict(reversed(line.split("  ", 1)) for line in sums.read_text().splitlines() if line)
    bad = [rel for rel, digest in expected.items()
           if not (experiment / rel).is_file()
           or hashlib.sha256((experiment / rel).read_bytes()).hexdigest() != digest]
    if not bad:
        return f"The regenerated experiment matches `synthetic_data/SHA256SUMS` ({len(expected)} files)."
    return (f"The regenerated experiment does **not** match `synthetic_data/SHA256SUMS`: {len(bad)} of "
            f"{len(expected)} files differ (first: `{bad[0]}`).")


def model_notes(pred) -> str:
    """What the model side's table means, each sentence from the table's own numbers: the trend with
    height per coating, the trend with coating, the PEG-bottom cell's contacts, a cell that let go of
    the top face, and each condition whose run did not reach a steady state
    (docs/investigations/2026-12-24-chamber-stability.md)."""
    lines = []
    by = pred.set_index(["chamber_height_um", "bottom_coating"]).speed_um_per_s
    heights = sorted({h for h, _ in by.index})
    ratio_all = pd.to_numeric(pred.get("contact_ratio_bottom_over_top", pd.Series(np.nan, index=pred.index)),
                              errors="coerce")
    for coating in sorted(pred.bottom_coating.unique()):
        d = pred[pred.bottom_coating.eq(coating) & pred.speed_um_per_s.notna()].sort_values("chamber_height_um")
        if len(d) < 2:
            continue
        v = 60 * d.speed_um_per_s.to_numpy()
        hs = " / ".join(f"{h:g}" for h in d.chamber_height_um)
        vs = " / ".join(f"{x:.2f}" for x in v)
        word = ("falls" if (np.diff(v) < 0).all() else "rises" if (np.diff(v) > 0).all() else "is not monotone")
        lines.append(f"The model's {coating}-bottom speed {word} with the chamber height: {vs} um/min at "
                     f"h = {hs} um.")
    faster = [h for h in heights if ("PEG" in by[h].index and "PDMS" in by[h].index
                                     and by[h]["PEG"] > by[h]["PDMS"])]
    if faster:
        text = ("The model's PEG-bottom cell is faster than its PDMS-bottom one at h = "
                + ", ".join(f"{h:g}" for h in faster) + " um")
        peg = pred[pred.bottom_coating.eq("PEG")].assign(_r=ratio_all).sort_values("chamber_height_um")
        if peg["_r"].notna().any():
            rs = " / ".join("none" if r == 0 else f"{r:.2f}" for r in peg["_r"].fillna(np.nan))
            text += (f": on the weak (10 pN) bottom its bottom contact is {rs} of its top one at h = "
                     + " / ".join(f"{h:g}" for h in peg.chamber_height_um)
                     + " um, so it holds the chamber with less of the weak face")
        lines.append(text + ".")
    pdms = pred[pred.bottom_coating.eq("PDMS")].assign(_r=ratio_all).sort_values("chamber_height_um")
    if len(pdms) and pdms["_r"].notna().all() and (pdms["_r"] - 1).abs().max() < 0.05:
        lines.append("The PDMS-bottom cell touches both faces alike (bottom/top contact "
                     + " / ".join(f"{r:.2f}" for r in pdms["_r"]) + "): with equal adhesion the chamber's "
                     "steady state is mirror-symmetric.")
    released = pred[pred.bottom_coating.eq("PDMS") & ratio_all.isna() & pred.speed_um_per_s.notna()
                    & ("contact_ratio_bottom_over_top" in pred)]
    if len(released):
        lines.append("At h = " + ", ".join(f"{h:g}" for h in released.chamber_height_um) + " um the PDMS-bottom "
                     "cell let go of the top face and crawls on the bottom alone under the ceiling, like a cell "
                     "on one substrate (docs/investigations/2026-12-16-chamber-symmetry.md in the cellwet "
                     "sources).")
    unsteady = pred[~pred.steady.astype(bool)]
    if len(unsteady):
        which = "; ".join(f"h = {r.chamber_height_um:g} um {r.bottom_coating}" for _, r in unsteady.iterrows())
        lines.append(f"Not steady by the run's time limit: {which}. Their speeds are the mean over the last "
                     "window; raise the scene's max_time_s (`cellwet simulate chamber --set max_time_s=...`).")
    return ("\n" + "\n".join(f"- {x}" for x in lines) + "\n") if lines else ""


@releases_out_dirs
def run_demo(out: str | Path, *, force: bool = False, preset: str = "standard",
             prediction_max_time_s: float | None = None) -> dict:
    """The whole chain; ``preset`` and ``prediction_max_time_s`` shorten the model side (tests)."""
    t0 = time.perf_counter()
    outp = prepare_out_dir(out, force=force)
    cfg = SynthConfig.small()
    print(f"1/5 model stage (one {preset} chamber simulation per height and coating, 2 processes) ...",
          flush=True)
    (outp / "model").mkdir(exist_ok=True)
    specs = model_specs(cfg.heights_um, cfg.coatings, preset=preset, max_time_s=prediction_max_time_s)
    runs = run_sweep(specs, outp / "model" / "cache", jobs=2, progress=True)
    pred = predictions_table(runs, preset=preset)
    write_csv(outp / "model" / "model_predictions.csv", pred)
    conditions = conditions_from_results(specs, runs)
    write_table(outp / "model" / "model_conditions.json", conditions, command="cellwet demo")
    diff = table_differences(conditions, read_table(BUNDLED_TABLE))
    print("2/5 synthetic experiment rendered from those runs ...", flush=True)
    write_experiment(outp / "experiment", cfg, seed=BUNDLED_SEED, model=conditions, force=True)
    bundle = bundle_check(outp / "experiment")
    print("3/5 analysis and statistics (2 processes) ...", flush=True)
    res = analyze_manifest(outp / "experiment" / "manifest.csv", out=outp / "analysis", force=True, jobs=2)
    print("4/5 model vs experiment ...", flush=True)
    cmp = compare(outp / "analysis", outp / "model", out=outp / "compare", force=True)
    print("5/5 closed loop and analysis vs truth ...", flush=True)
    rec = evaluate_recovery(outp / "experiment", outp / "analysis")
    write_csv(outp / "analysis_vs_truth.csv", rec["conditions"])
    loop = closed_loop(outp / "experiment", outp / "analysis")
    write_csv(outp / "closed_loop.csv", loop)
    report = outp / "REPORT.md"
    analysis_md = (outp / "analysis" / "report.md").read_text().replace("](", "](analysis/")
    t = cmp["table"]
    ratio_text = ["" if not np.isfinite(r) else f"{r:.2f}"
                  for r in pd.to_numeric(t.contact_ratio_bottom_over_top, errors="coerce")]
    table = markdown_table(t.assign(contact_ratio_text=ratio_text,
                                    **{c: 60 * t[c] for c in ("exp_mean_vx_um_per_s", "exp_sem_vx_um_per_s",
                                                              "speed_um_per_s")}), {
        "height (um)": "{chamber_height_um:g}", "bottom": "{bottom_coating}",
        "experiment V_x (um/min, mean +/- SEM)": "{exp_mean_vx_um_per_s:.2f} +/- {exp_sem_vx_um_per_s:.2f}",
        "cells": "{n_cells:.0f}", "model speed (um/min)": "{speed_um_per_s:.2f}",
        "model H_eff (um)": "{effective_height_um:.2f}",
        "model bottom/top contact": "{contact_ratio_text}", "model steady": "{steady}"})
    text = ["# cellwet demo report\n",
            f"Model stage: one `{preset}` chamber simulation per condition (coating to adhesion: PDMS "
            "30 pN, PEG 10 pN, top PDMS 30 pN; cellwet/synth/model_stage.py). Synthetic experiment "
            "rendered from those runs (`cellwet synth --small --seed 2019`: ground truth in "
            "`experiment/truth/`, never read by the analysis), analysed with `cellwet analyze`, then "
            "compared with the same runs.\n",
            bundle + (" The model stage reproduces the committed model table." if not diff else
                      " The model stage differs from the committed model table: " + "; ".join(diff) + "."),
            "\n## Closed loop: recovered vs model\n",
            closed_loop_section(loop),
            "\n## Model vs experiment\n",
            "![compare](compare/compare.png)\n",
            table,
            "\n\nAgreement (`compare/agreement.json`): the experiment's means are {:.3f} of the model's speeds "
            "(slope through the origin; {:.3f}-{:.3f} per condition), Pearson r {:.3f} over {} conditions."
            .format(cmp["agreement"]["slope_exp_over_model"], cmp["agreement"]["min_exp_over_model"],
                    cmp["agreement"]["max_exp_over_model"], cmp["agreement"]["pearson_r"],
                    cmp["agreement"]["n_conditions"]),
            "\n\nA model bottom/top contact of 0 means the simulated cell left the bottom and crawls on "
            "the top face alone; an empty one, that it let go of the top face.\n",
            model_notes(pred),
            "## Analysis vs ground truth\n",
            recovery_section(rec),
            analysis_md]
    atomic_write_text(report, "\n".join(text))
    return dict(wall_s=time.perf_counter() - t0, report=str(report), n_cells=res["n_cells"],
                closed_loop=loop, bundle=bundle, table_differences=diff)


def closed_loop_section(loop: pd.DataFrame) -> str:
    """Markdown: per condition the recovered V_x and area ratio beside the model's values."""
    fmt = lambda v, f: "-" if not np.isfinite(v) else format(v, f)  # noqa: E731
    rows = loop.assign(
        v_rec=[fmt(60 * v, ".2f") for v in loop.recovered_vx_um_per_s],
        v_mod=[fmt(60 * v, ".2f") for v in loop.model_speed_um_per_s],
        v_err=[fmt(v, "+.1%") for v in loop.speed_error],
        r_rec=[fmt(v, ".2f") for v in loop.recovered_area_ratio],
        r_mod=[fmt(v, ".2f") for v in loop.model_contact_ratio_bottom_over_top],
        r_err=[fmt(v, "+.2f") for v in loop.ratio_error])
    table = markdown_table(rows, {
        "height (um)": "{chamber_height_um:g}", "bottom": "{bottom_coating}", "model steady": "{model_steady}",
        "recovered V_x (um/min)": "{v_rec}", "model speed (um/min)": "{v_mod}", "recovered / model - 1": "{v_err}",
        "recovered area ratio": "{r_rec}", "model contact ratio": "{r_mod}", "difference": "{r_err}"})
    n_v = int((loop.speed_error.abs() <= 0.05).sum())
    ok_r = loop.ratio_error.notna()
    n_r = int((loop.ratio_error[ok_r].abs() <= 0.05).sum())
    return "\n".join([table, "",
                      f"Within the issue's 5% of the model speed: {n_v} of {len(loop)} conditions; within 0.05 of "
                      f"the model's contact ratio: {n_r} of {int(ok_r.sum())} conditions with a defined ratio "
                      "(no bottom contact: ratio 0; no top contact: undefined; docs/synthetic-experiment.md). "
                      "The speed's shortfall splits into the image analysis "
                      "on the segments it kept and which segments it kept: see *Analysis vs ground truth*.", ""])
