"""``cellwet demo``: the whole chain on the bundled synthetic experiment.

synthetic experiment (regenerated from its seed, byte-identical to the checksums in
``synthetic_data/``) -> analysis -> statistics -> model predictions (one small simulation) ->
model-vs-experiment comparison -> one report page.
"""

from __future__ import annotations

import time
from pathlib import Path

from cellwet.outputs import atomic_write_text, markdown_table, prepare_out_dir, releases_out_dirs, write_csv
from cellwet.report.compare import compare
from cellwet.synth.evaluate import evaluate_recovery, recovery_section
from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.workflows.analyze import analyze_manifest
from cellwet.workflows.predictions import chamber_predictions

BUNDLED_SEED = 2019


def model_notes(pred) -> str:
    """What the model side's table means: the trend with coating, and each condition whose run did
    not reach a steady state (docs/investigations/2026-12-16-chamber-symmetry.md)."""
    lines = []
    by = pred.set_index(["chamber_height_um", "bottom_coating"]).speed_um_per_s
    heights = sorted({h for h, _ in by.index})
    faster = [h for h in heights if ("PEG" in by[h].index and "PDMS" in by[h].index
                                     and by[h]["PEG"] > by[h]["PDMS"])]
    if faster:
        lines.append("The model's PEG-bottom cell is faster than its PDMS-bottom one at h = "
                     + ", ".join(f"{h:g}" for h in faster) + " um: on the weak (10 pN) bottom it spreads "
                     "onto the 30 pN top face and crawls there with a small bottom contact or none.")
    unsteady = pred[~pred.steady.astype(bool)]
    if len(unsteady):
        which = "; ".join(f"h = {r.chamber_height_um:g} um {r.bottom_coating}" for _, r in unsteady.iterrows())
        lines.append(f"Not steady by the run's time limit: {which}. Their speeds are the mean over the last "
                     "window. In the 30/30 pN chambers the model has no steady state at `standard` near "
                     "h = 5 um (the contacts rock between the faces; steady at `accurate`) and near h = 7 um "
                     "(the top contact shrinks until the cell lets go of the top face, then a slow "
                     "oscillation): docs/investigations/2026-12-16-chamber-symmetry.md in the cellwet "
                     "sources.")
    return ("\n" + "\n".join(f"- {x}" for x in lines) + "\n") if lines else ""


@releases_out_dirs
def run_demo(out: str | Path, *, force: bool = False, preset: str = "standard",
             prediction_max_time_s: float | None = None) -> dict:
    """The whole chain; ``preset`` and ``prediction_max_time_s`` shorten the model side (tests)."""
    t0 = time.perf_counter()
    outp = prepare_out_dir(out, force=force)
    cfg = SynthConfig.small()
    print("1/4 synthetic experiment ...", flush=True)
    write_experiment(outp / "experiment", cfg, seed=BUNDLED_SEED, force=True)
    print("2/4 analysis and statistics ...", flush=True)
    res = analyze_manifest(outp / "experiment" / "manifest.csv", out=outp / "analysis", force=True)
    print(f"3/4 model predictions (one {preset} chamber simulation per height and coating, "
          "2 processes) ...", flush=True)
    (outp / "model").mkdir(exist_ok=True)
    pred, runs = chamber_predictions(cfg.heights_um, cfg.coatings, preset=preset, jobs=2,
                                     cache_dir=outp / "model" / "cache",
                                     max_time_s=prediction_max_time_s)
    write_csv(outp / "model" / "model_predictions.csv", pred)
    print("4/4 model vs experiment, analysis vs truth ...", flush=True)
    cmp = compare(outp / "analysis", outp / "model", out=outp / "compare", force=True)
    rec = evaluate_recovery(outp / "experiment", outp / "analysis")
    write_csv(outp / "analysis_vs_truth.csv", rec["conditions"])
    report = outp / "REPORT.md"
    analysis_md = (outp / "analysis" / "report.md").read_text().replace("](", "](analysis/")
    t = cmp["table"]
    table = markdown_table(t.assign(**{c: 60 * t[c] for c in ("exp_mean_vx_um_per_s", "exp_sem_vx_um_per_s",
                                                             "speed_um_per_s")}), {
        "height (um)": "{chamber_height_um:g}", "bottom": "{bottom_coating}",
        "experiment V_x (um/min, mean +/- SEM)": "{exp_mean_vx_um_per_s:.2f} +/- {exp_sem_vx_um_per_s:.2f}",
        "cells": "{n_cells:.0f}", "model speed (um/min)": "{speed_um_per_s:.2f}",
        "model H_eff (um)": "{effective_height_um:.2f}",
        "model bottom/top contact": "{contact_ratio_bottom_over_top:.2f}", "model steady": "{steady}"})
    text = ["# cellwet demo report\n",
            "Synthetic experiment (`cellwet synth --small --seed 2019`: ground truth in "
            "`experiment/truth/`, never read by the analysis) analysed with `cellwet analyze`, "
            "then compared with the model.\n",
            "## Model vs experiment\n",
            "![compare](compare/compare.png)\n",
            table,
            f"\n\nModel: one chamber simulation per condition (`{preset}` preset; coating to adhesion: "
            "PDMS 30 pN, PEG 10 pN, top PDMS 30 pN; see cellwet/workflows/predictions.py). The "
            "synthetic cells' speeds come from their own stated mapping (cellwet/synth/experiment.py), "
            "so model and experiment agree only as far as those two mappings do. A model bottom/top contact "
            "of 0 means the simulated cell left the bottom and crawls on the top face alone; an empty one, "
            "that it let go of the top face.\n",
            model_notes(pred),
            "## Analysis vs ground truth\n",
            recovery_section(rec),
            analysis_md]
    atomic_write_text(report, "\n".join(text))
    return dict(wall_s=time.perf_counter() - t0, report=str(report), n_cells=res["n_cells"])

