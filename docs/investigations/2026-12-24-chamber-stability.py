"""Is the mirror-symmetric 30/30 pN chamber state stable? (docs/investigations/2026-12-24-chamber-stability.md)

For one reading (eta_a, band rule), height and preset: start the chamber mirror-symmetric
(``chamber_start = symmetric``: faces centred, no face sweep, so the discrete mirror is exact),
run T1 seconds towards the symmetric state, then add a small antisymmetric perturbation (the cell
shifted up by ``shift_um``, spectrally, so that the perturbation is smooth and odd under the
mirror to first order) and follow the asymmetry a(t) = max |phi - mirror(phi)|. Its growth rate
(1/s) is the slope of log a(t) fitted over the window where a lies between 1e-10 and 1e-3 after the
first 10 s (the fast modes' decay), or, when a decays, over the whole window above 1e-12. A positive
rate: the symmetric state is unstable; negative: stable.

    python3 docs/investigations/2026-12-24-chamber-stability.py --eta 250 --rule sum --h 6 --preset standard
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from cellwet.sim.model import CellModel
from cellwet.sim.run import Observer, default_observers, run
from cellwet.sim.scene import build_scene


class MirrorWatch(Observer):
    def __init__(self, every: int):
        self.every = every
        self.t: list[float] = []
        self.a: list[float] = []
        self.contacts: list[tuple[float, float]] = []

    def __call__(self, model, state, info, record):
        g = model.grid
        mirror = (g.ny - np.arange(g.ny)) % g.ny
        self.t.append(float(state.t_s))
        self.a.append(float(np.abs(state.phi - state.phi[mirror]).max()))
        return None


def shifted(phi: np.ndarray, dy_um: float, shift_um: float) -> np.ndarray:
    k = 2 * np.pi * np.fft.fftfreq(phi.shape[0], d=dy_um)
    return np.real(np.fft.ifft(np.fft.fft(phi, axis=0) * np.exp(-1j * k * shift_um)[:, None], axis=0))


def growth_rate(t: np.ndarray, a: np.ndarray, t0: float) -> tuple[float, str]:
    m = (t >= t0 + 10.0) & (a > 1e-12)
    grow = m & (a < 1e-3) & (a > 1e-10)
    if a[m][-1] > a[m][0] and grow.sum() > 5:
        sel = grow
    else:
        sel = m
    if sel.sum() < 5:
        return float("nan"), "too few points"
    slope = np.polyfit(t[sel], np.log(a[sel]), 1)[0]
    return float(slope), f"fit over t = {t[sel][0]:.0f}-{t[sel][-1]:.0f} s, a {a[sel][0]:.2e} -> {a[sel][-1]:.2e}"


def study(eta: float, rule: str, h: float, preset: str, *, t1_s: float, t2_s: float, shift_um: float) -> dict:
    sets = {"protrusion_coefficient": eta, "band_rule": rule, "chamber_height_um": h, "chamber_start": "symmetric",
            "steady_window_s": 1e4, "max_time_s": t1_s}
    sc = build_scene("chamber", preset_name=preset, sets=sets)
    model = CellModel(sc.params, sc.numerics)
    every = max(1, int(round(1.0 / sc.numerics.dt_s)))
    w1 = MirrorWatch(every)
    state, rec = run(model, observers=default_observers(model) + [w1])
    roundoff_t, roundoff_a = np.array(w1.t), np.array(w1.a)
    last = rec.samples[-1]
    sym = {"speed_um_per_s": float(np.polyfit([s.t_s for s in rec.samples[-20:]],
                                              [s.x_c_um for s in rec.samples[-20:]], 1)[0]),
           "effective_height_um": last.effective_height_um, "contact_bottom_um": last.contact_length_bottom_um,
           "contact_top_um": last.contact_length_top_um, "asymmetry_at_t1": float(roundoff_a[-1])}
    sc2 = build_scene("chamber", preset_name=preset, sets={**sets, "max_time_s": t1_s + t2_s})
    model2 = CellModel(sc2.params, sc2.numerics)
    state.phi = shifted(state.phi, model2.grid.dy, shift_um)  # in the rows' coordinate (mean row width)
    w2 = MirrorWatch(every)
    state2, rec2 = run(model2, state, observers=default_observers(model2) + [w2], record=rec)
    t, a = np.array(w2.t), np.array(w2.a)
    rate, how = growth_rate(t, a, t1_s)
    s2 = rec2.samples[-1]
    # the roundoff-seeded growth over the first phase (as the 2026-12-16 study measured it)
    rm = (roundoff_a > 1e-13) & (roundoff_a < 1e-3) & (roundoff_t > 20)
    r_rate = float(np.polyfit(roundoff_t[rm], np.log(roundoff_a[rm]), 1)[0]) if rm.sum() > 5 else float("nan")
    return {"eta_a_pN": eta, "band_rule": rule, "h_um": h, "preset": preset, "grid": [model.grid.nx, model.grid.ny],
            "symmetric_state": sym, "perturbation_shift_um": shift_um,
            "growth_rate_per_s": rate, "fit": how, "roundoff_growth_rate_per_s": r_rate,
            "asymmetry_end": float(a[-1]), "t_end_s": float(t[-1]),
            "end": {"contact_bottom_um": s2.contact_length_bottom_um, "contact_top_um": s2.contact_length_top_um,
                    "effective_height_um": s2.effective_height_um},
            "trace": {"t_s": [round(x, 2) for x in t[::5]], "asymmetry": [float(f"{x:.3e}") for x in a[::5]]}}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--eta", type=float, default=250.0)
    ap.add_argument("--rule", default="sum")
    ap.add_argument("--h", type=float, default=6.0)
    ap.add_argument("--preset", default="standard")
    ap.add_argument("--t1", type=float, default=150.0)
    ap.add_argument("--t2", type=float, default=150.0)
    ap.add_argument("--shift-um", type=float, default=1e-6)
    ap.add_argument("--out")
    a = ap.parse_args()
    r = study(a.eta, a.rule, a.h, a.preset, t1_s=a.t1, t2_s=a.t2, shift_um=a.shift_um)
    text = json.dumps(r, indent=1)
    if a.out:
        open(a.out, "w").write(text)
    brief = {k: v for k, v in r.items() if k != "trace"}
    print(json.dumps(brief))
