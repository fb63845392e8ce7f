"""The static cap (v = 0) as the direct solve's known answer: does the cap have a steady state to
find, and does Newton find it?

    python3 docs/investigations/2026-12-24-static-cap-newton.py PRESET FOLLOW_S [KEY=VALUE ...]

1. Time-steps ``static_wetting`` at PRESET (with the ``--set``-like overrides) for FOLLOW_S seconds
   and prints, every 10 s, how far phi moved over those 10 s (max norm), the largest flow speed
   inside the cell (phi > 1/2) and outside it, and the contact angle of the state; at the end, the
   flow's largest and mean speed in the cell, at its interface, in the medium and in the substrate.
2. Runs :func:`cellwet.sim.newton.solve_travelling_wave` (its defaults, no fallback) and prints the
   Newton residuals, the speed, the cost and the contact angle of Newton's state, and how far that
   state is from the time-stepped one at FOLLOW_S.

Young's angle for the scene (A = 20 pN, gamma as the scene sets it) is printed beside them.
"""

import sys
import time

import numpy as np

from cellwet.sim import observables as obs
from cellwet.sim.model import CellModel
from cellwet.sim.newton import solve_travelling_wave
from cellwet.sim.scene import build_scene


def _value(text: str):
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def main(preset: str, follow_s: float, sets: dict) -> None:
    sc = build_scene("static_wetting", preset_name=preset, sets=sets)
    m = CellModel(sc.params, sc.numerics)
    geo = m.geometry_of(m.initial_state())
    p = sc.params

    def angle(phi):
        return obs.contact_angle(phi, m.grid, geo.bottom_y_um, margin_um=p.interface_width_um)["contact_angle_deg"]

    young = obs.young_cap(m.grid.integrate(m.initial_state().phi), p.adhesion_pN, p.tension_pN)
    print(f"static_wetting {preset} {sets}: dt {sc.numerics.dt_s} s, face sweep {m.sweep_steps} steps, "
          f"Young's angle {young['contact_angle_deg']:.2f} deg", flush=True)
    st = m.initial_state()
    n10 = int(round(10.0 / sc.numerics.dt_s))
    prev = st.phi.copy()
    t0 = time.perf_counter()
    while st.t_s < follow_s - 1e-9:
        for _ in range(n10):
            st, _info = m.step(st)
        inside = st.phi > 0.5
        speed = np.hypot(st.ux, st.uy)
        print(f"t {st.t_s:6.1f} s: max|dphi| over 10 s {np.abs(st.phi - prev).max():.2e}, max|u| in the cell "
              f"{speed[inside].max():.2e} um/s, outside {speed[~inside].max():.2e} um/s, angle {angle(st.phi):.3f} deg",
              flush=True)
        prev = st.phi.copy()
    print(f"time-stepped {follow_s:g} s in {time.perf_counter() - t0:.1f} s wall", flush=True)
    chi = m.geometry_of(st).chi
    speed = np.hypot(st.ux, st.uy)
    for label, mask in (("inside the cell (phi > 0.99)", st.phi > 0.99),
                        ("the interface, medium side (0.01 < phi <= 0.5, chi < 0.5)",
                         (st.phi > 0.01) & (st.phi <= 0.5) & (chi < 0.5)),
                        ("the medium (phi <= 0.01, chi < 0.5)", (st.phi <= 0.01) & (chi < 0.5)),
                        ("inside the substrate (chi >= 0.5)", chi >= 0.5)):
        if mask.any():
            print(f"flow at {st.t_s:g} s, {label}: max |u| {speed[mask].max():.3f}, mean {speed[mask].mean():.3f} um/s")
    out = solve_travelling_wave(sc, approach_s=60.0, fallback=False)
    phi = out["state"].phi
    print(f"newton: {out['message']}; ||F||_inf {' -> '.join('%.1e' % r for r in out['residual_norms'])}; "
          f"speed {out['speed_um_per_s']:.3e} um/s, {out['map_evaluations']} maps of {out['period_s']:g} s "
          f"(Stokes {out['stokes_iterations']} sweeps per step), {out['wall_s']:.1f} s wall all told", flush=True)
    print(f"newton's state: angle {angle(phi):.3f} deg; max|phi_newton - phi_stepped({follow_s:g} s)| "
          f"{np.abs(phi - st.phi).max():.2e}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), {k: _value(v) for k, v in (a.split("=", 1) for a in sys.argv[3:])})
