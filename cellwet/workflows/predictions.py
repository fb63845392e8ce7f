"""Model predictions for the chamber conditions of an experiment, from chamber simulations.

For each chamber height h and bottom coating, one ``chamber`` scene is run (Table S1 otherwise)
with the stated coating-to-adhesion mapping :data:`COATING_ADHESION_PN`: the top is PDMS
(30 pN, the paper's symmetric chamber of Fig. 3a,b); a PDMS bottom is 30 pN too; a PEG bottom, to
which cells barely adhere, is taken as 10 pN (the weak end of the paper's Fig. 3c,d sweep).
The outputs are the steady speed, H_eff and the bottom/top contact-length ratio (the model's
counterpart of the experiment's ``area_ratio_bottom_over_top``). Runs go through the cached sweep
runner, so a repeated call with the same cache costs nothing; they are the same runs as the
synthetic experiment's model stage (:mod:`cellwet.synth.model_stage`, same specs, same keys).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from cellwet.sim.sweep import run_sweep
from cellwet.synth.model_stage import COATING_ADHESION_PN, TOP_ADHESION_PN, model_specs

__all__ = ["COATING_ADHESION_PN", "TOP_ADHESION_PN", "chamber_predictions", "predictions_table"]


def predictions_table(results: list[dict], *, preset: str) -> pd.DataFrame:
    """``model_predictions.csv`` from the chamber runs' results (labelled with height and coating)."""
    rows = []
    for r in results:
        bad = r.get("error")
        rows.append(dict(chamber_height_um=r["chamber_height_um"], bottom_coating=r["bottom_coating"],
                         speed_um_per_s=float("nan") if bad else r["speed_um_per_s"],
                         effective_height_um=float("nan") if bad else r["effective_height_um"],
                         contact_ratio_bottom_over_top=(
                             float("nan") if bad or r.get("contact_ratio_bottom_over_top") is None
                             else r["contact_ratio_bottom_over_top"]),
                         steady=bool(r.get("steady")), error=bad or "",
                         source=(f"chamber simulation ({preset}), bottom "
                                 f"{COATING_ADHESION_PN[r['bottom_coating']]:g} pN / top {TOP_ADHESION_PN:g} pN")))
    return pd.DataFrame(rows)


def chamber_predictions(heights_um, coatings, *, preset: str = "draft", cache_dir: str | Path,
                        jobs: int = 1, max_time_s: float | None = None) -> tuple[pd.DataFrame, list[dict]]:
    """One chamber simulation per (height, coating): speed, H_eff, contact ratio."""
    specs = model_specs(heights_um, coatings, preset=preset, max_time_s=max_time_s)
    results = run_sweep(specs, Path(cache_dir), jobs=jobs, progress=False)
    return predictions_table(results, preset=preset), results
