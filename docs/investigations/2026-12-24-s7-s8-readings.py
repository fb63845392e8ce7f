"""Figs. S7 and S8 under their readings, at two resolutions (docs/investigations/2026-12-24-s7-s8-readings.md).

S7 ("lambda/h = 0.5" with two bands): ``band_fraction = 0.5`` gives each face's band the width
h/2 (the two bands together 2 x h/2 = h, summed); ``band_fraction = 0.25`` makes the two bands
together h/2 (lambda read as the whole active layer). S8 (the whole front, whose printed formula
``-phi rho_a (1 - chi) eps |grad phi|^2 n n`` has no eta_a): eta_a kept (250 pN, the default), and
the literal formula, eta_a = 1 pN. Each at h = 4, 6, 8, 10 um, 30/30 pN, at `standard` and
`accurate`, through the sweep runner (cached under CACHE):

    python3 docs/investigations/2026-12-24-s7-s8-readings.py --cache CACHE --jobs 2 --out TABLE.csv
"""

from __future__ import annotations

import argparse

import pandas as pd

from cellwet.sim.sweep import run_sweep, spec

H = (4.0, 6.0, 8.0, 10.0)
CASES = {
    "s7 each band h/2 (band_fraction 0.5)": dict(protrusion_mode="band_fraction", band_fraction=0.5),
    "s7 both bands h/2 (band_fraction 0.25)": dict(protrusion_mode="band_fraction", band_fraction=0.25),
    "s8 whole front, eta_a 250 pN": dict(protrusion_mode="whole_front"),
    "s8 whole front, literal (eta_a 1 pN)": dict(protrusion_mode="whole_front", protrusion_coefficient=1.0),
}

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--presets", default="standard,accurate")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    specs = [spec("chamber", p, {"case": c, "preset": p, "chamber_height_um": h}, chamber_height_um=h, **kw)
             for p in a.presets.split(",") for c, kw in CASES.items() for h in H]
    res = run_sweep(specs, a.cache, jobs=a.jobs)
    rows = [{k: r.get(k) for k in ("case", "preset", "chamber_height_um", "speed_um_per_s", "effective_height_um",
                                   "contact_length_bottom_um", "contact_length_top_um", "steady", "sim_time_s",
                                   "speed_scatter_um_per_s", "error")} for r in res]
    df = pd.DataFrame(rows)
    df.to_csv(a.out, index=False)
    for (c, p), g in df.groupby(["case", "preset"], sort=False):
        v = g.sort_values("chamber_height_um").speed_um_per_s
        print(f"{c} [{p}]: speeds {v.round(4).tolist()} um/s, spread {(v.max() - v.min()) / v.mean():.3f}, "
              f"H_eff {g.effective_height_um.round(2).tolist()}, steady {g.steady.tolist()}")
