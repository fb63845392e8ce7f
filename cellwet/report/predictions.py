"""Model predictions for the chamber conditions of an experiment.

What is computed (stated in every output): one single-substrate simulation (Table S1, A = 20 pN)
gives a steady speed v1 and effective height H1; the rectangle model (Eq. 6) says
``v H_eff = lambda beta / (4 nu)`` is a constant, so a cell filling a chamber of height h
(H_eff ~ h) moves at ``v1 H1 / h``. The coating effect needs confined, asymmetric-adhesion
simulations (Fig. 3c,d) that this release does not run here, so both coatings get the same
prediction and ``contact_ratio_bottom_over_top`` is left empty.
"""

from __future__ import annotations

import pandas as pd

from cellwet.sim.results import run_scene
from cellwet.sim.scene import build_scene


def chamber_predictions(heights_um, coatings, *, preset: str = "draft") -> tuple[pd.DataFrame, dict]:
    scene = build_scene("single_substrate", preset_name=preset)
    _, _, _, s = run_scene(scene)
    v1, h1 = s["speed_um_per_s"], s["effective_height_um"]
    rows = [dict(chamber_height_um=h, bottom_coating=c, speed_um_per_s=v1 * h1 / h,
                 effective_height_um=h, contact_ratio_bottom_over_top=float("nan"),
                 source=f"v1*H1/h, v1={v1:.4g} um/s, H1={h1:.3g} um from single_substrate ({preset})")
            for h in heights_um for c in coatings]
    return pd.DataFrame(rows), s
