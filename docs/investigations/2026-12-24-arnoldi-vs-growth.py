"""The chamber's leading odd growth rate two ways, on the same numerics (docs/continuation.md, "Stability"):

1. Arnoldi on the linearised period map at the symmetric state that Newton finds
   (``cellwet.sim.branches.stability``);
2. the measured growth (or decay) of a small odd perturbation (the Arnoldi mode, 1e-8 of phi's range
   where it grows, 1e-4 where it decays) of that state under the time-stepper the map is made of
   (``--numerics map``: the Stokes iteration at a fixed 3 sweeps per step; ``scene``: the scene's own
   stopping rule): a(t) = max |phi - M phi|, its log-slope fitted where 1e-9 < a < 1e-3 after the
   first 20 s (growth), or from 2 s until a has fallen a hundredfold (decay; later the odd part the
   carried velocity's slow modes keep, at about 1e-3 of the start, dominates a).

    python3 docs/investigations/2026-12-24-arnoldi-vs-growth.py --eta 1000 --rule max --h 6 \\
        [--box-factor 2.0833333 --ny 32]   # the figures' box at h = 6 um (12.5 um, 32 rows)
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from cellwet.sim.branches import ChamberFamily, approach, mirror, solve_at, stability
from cellwet.sim.model import CellModel, State
from cellwet.sim.run import Observer, default_observers, run


class Asymmetry(Observer):
    def __init__(self):
        self.t, self.a = [], []

    def __call__(self, model, state, info, record):
        self.t.append(float(state.t_s))
        self.a.append(float(np.abs(state.phi - mirror(state.phi)).max()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--eta", type=float, default=250.0)
    ap.add_argument("--rule", default="sum")
    ap.add_argument("--h", type=float, default=6.0)
    ap.add_argument("--preset", default="standard")
    ap.add_argument("--box-factor", type=float, default=2.5)
    ap.add_argument("--ny", type=int)
    ap.add_argument("--follow-s", type=float, default=150.0)
    ap.add_argument("--numerics", choices=("map", "scene"), default="map")
    a = ap.parse_args()
    t0 = time.perf_counter()
    fam = ChamberFamily({"protrusion_coefficient": a.eta, "band_rule": a.rule}, preset=a.preset, h_max_um=10.0,
                        box_factor=a.box_factor, ny=a.ny, symmetric=True)
    p = solve_at(fam, approach(fam, a.h, time_s=60.0), a.h)
    st = stability(fam, p.x, a.h, count=4)
    k = int(np.flatnonzero(st.odd_fraction > 0.5)[0])
    arnoldi = float(st.growth_rate_per_s[k])
    t_arnoldi = time.perf_counter() - t0
    sc = fam.scene(a.h)
    num = fam.map_at(a.h).model.numerics if a.numerics == "map" else sc.numerics
    model = CellModel(sc.params, replace(num, max_time_s=a.follow_s, steady_window_s=1e4))
    mode = st.modes[k] / np.abs(st.modes[k]).max()
    phi = p.x.reshape(model.grid.shape) + (1e-8 if arnoldi > 0 else 1e-4) * mode
    ux, uy = fam.map_at(a.h).velocity(phi)
    watch = Asymmetry()
    run(model, State(phi, ux, uy), [o for o in default_observers(model) if type(o).__name__ != "SteadyState"]
        + [watch])
    t, amp = np.array(watch.t), np.array(watch.a)
    if arnoldi > 0:
        sel = (t > 20.0) & (amp > 1e-9) & (amp < 1e-3)
    else:
        a2 = amp[np.searchsorted(t, 2.0)]
        end = np.flatnonzero((t > 2.0) & (amp < 1e-2 * a2))
        sel = (t >= 2.0) & (t <= (t[end[0]] if end.size else t[-1]))
    slope = float(np.polyfit(t[sel], np.log(amp[sel]), 1)[0]) if sel.sum() > 5 else float("nan")
    out = {"numerics": a.numerics, "eta_a_pN": a.eta, "band_rule": a.rule, "h_um": a.h, "preset": a.preset,
           "grid": list(model.grid.shape),
           "box_um": model.grid.ly_um, "symmetric_speed_um_per_s": p.speed, "arnoldi_odd_rate_per_s": arnoldi,
           "arnoldi_rates_per_s": [float(r) for r in st.growth_rate_per_s],
           "odd_fractions": st.odd_fraction.tolist(),
           "arnoldi_map_evaluations": st.map_evaluations, "arnoldi_wall_s": t_arnoldi,
           "measured_odd_rate_per_s": slope,
           "fit_window_s": [float(t[sel][0]), float(t[sel][-1])] if sel.any() else None,
           "relative_difference": (arnoldi - slope) / abs(slope) if slope else None}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
