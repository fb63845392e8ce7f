"""The exact Stokes solve at a state of `standard`'s swept orbit, and steps taken with it
(2026-12-24-stokes-lag.md, "The exact solve is not a stable scheme at standard's dt").

    python3 docs/investigations/2026-12-24-stokes-exact.py compare [T]
    python3 docs/investigations/2026-12-24-stokes-exact.py steps TOL DT_FACTOR DURATION [T]

Both first run the one-substrate A = 20 pN scene at `standard` (as it is: the Richardson iteration
to ``stokes_tol`` 1e-2) for T s of model time (200 by default).

``compare``: at that state, the velocity the run carries against the exact solve of the same
equation (preconditioned CG to a relative residual of 1e-10, at most 5000 iterations), against the
exact solve with the Nyquist modes (where the first derivatives vanish) taken out of the equation,
and against 3000 Richardson sweeps; per band of phi, the rms of the difference and its share of the
centre-of-mass speed that advection gives (``-int (x - x_c) u . grad phi / int phi``); and where the
exact field's energy lies in wavenumber, and its largest value.

``steps``: from that state on, CG to TOL (at most 2000 iterations) every step, at ``dt_s`` times
DT_FACTOR, for DURATION s of model time (the plain step; the sweep's period in seconds kept), the
largest speed (and where the step changed phi most, and the spectra of that change and of u_x) for
the first four steps and every 2 s of model time, stopping when the speed passes 5 um/s.
"""

import sys
import time
from dataclasses import replace

import numpy as np

from cellwet.sim import observables
from cellwet.sim.model import CellModel, State
from cellwet.sim.phasefield import phi_derivatives
from cellwet.sim.run import run
from cellwet.sim.scene import build_scene
from cellwet.sim.stokes import solve_cg, solve_richardson


def orbit_state(t_s: float):
    sc = build_scene("single_substrate", preset_name="standard",
                     sets={"adhesion_pN": 20.0, "max_time_s": t_s, "steady_window_s": 1e3})
    m = CellModel(sc.params, sc.numerics)
    s, _ = run(m)
    return sc, m, s


class WithoutNyquist:
    """``P L P`` with ``P`` the projection that zeroes the Nyquist column and row of a field."""

    def __init__(self, op):
        g = op.grid
        self.op, self.grid = op, g
        self.mask = np.ones((g.ny, g.nx // 2 + 1))
        self.mask[:, -1] = 0.0
        self.mask[g.ny // 2, :] = 0.0

    def project(self, a):
        return self.grid.real(self.mask * self.grid.hat(a))

    def apply(self, ux, uy):
        lx, ly = self.op.apply(self.project(ux), self.project(uy))
        return self.project(lx), self.project(ly)


def spectrum(a: np.ndarray) -> str:
    """The share of ``a``'s energy by ``max(|k_x|, |k_y|)`` as a fraction of Nyquist."""
    e = np.abs(np.fft.fft2(a)) ** 2
    ny, nx = a.shape
    kk = np.maximum(np.abs(np.fft.fftfreq(nx) * 2)[None, :], np.abs(np.fft.fftfreq(ny) * 2)[:, None])
    bands = [(0, .25), (.25, .5), (.5, .75), (.75, 1.01)]
    return ", ".join(f"{lo:g}-{min(hi, 1):g}: {e[(kk >= lo) & (kk < hi)].sum() / e.sum():.3f}" for lo, hi in bands)


def compare(t_s: float) -> None:
    sc, m, s = orbit_state(t_s)
    g = m.grid
    geo, drag = m._phase(s)
    d = phi_derivatives(g, s.phi)
    x_c = observables.centre_of_mass_x(s.phi, g)
    fx, fy, _ = m.forces(s.phi, d, s.t_s, x_c, geo)
    op = m.operator(s.phi, drag)
    exact = solve_cg(op, fx, fy, s.ux, s.uy, m.precond, tol=1e-10, max_iter=5000)
    rich = solve_richardson(op, fx, fy, s.ux, s.uy, m.precond, tol=1e-12, max_iter=3000)
    wn = WithoutNyquist(op)
    proj = solve_cg(wn, wn.project(fx), wn.project(fy), wn.project(s.ux), wn.project(s.uy), m.precond,
                    tol=1e-10, max_iter=5000)
    proj3 = solve_cg(wn, wn.project(fx), wn.project(fy), wn.project(s.ux), wn.project(s.uy), m.precond,
                     tol=1e-3, max_iter=5000)
    print(f"at {s.t_s:.0f} s: CG {exact.iterations} iterations, residual {exact.residual:.1e}; "
          f"without Nyquist {proj.iterations} iterations, residual {proj.residual:.1e} (to 1e-3: "
          f"{proj3.iterations}); Richardson {rich.iterations} sweeps, residual {rich.residual:.1e}")
    x = np.broadcast_to(np.arange(g.nx) * g.dx, g.shape) - x_c
    area = s.phi.sum()

    def advective(ux, uy, keep=True):
        return float((-x * (ux * d.phi_x + uy * d.phi_y) * keep).sum() / area)

    fields = {"the run's": (s.ux, s.uy), "exact (CG)": (exact.ux, exact.uy),
              "exact without Nyquist": (proj.ux, proj.uy), "3000 sweeps": (rich.ux, rich.uy)}
    for name, (ux, uy) in fields.items():
        j = np.unravel_index(np.abs(ux).argmax(), ux.shape)
        print(f"  {name} velocity: advective speed {advective(ux, uy):.6f} um/s, max |u_x| "
              f"{np.abs(ux).max():.4f} um/s at phi = {s.phi[j]:.1e}; u_x's energy by wavenumber / Nyquist: "
              f"{spectrum(ux)}")
    for name in ("exact (CG)", "exact without Nyquist"):
        ux, uy = fields[name]
        ex, ey = s.ux - ux, s.uy - uy
        print(f"  the run's against {name}:")
        for lo, hi in [(-1, 1e-3), (1e-3, 0.1), (0.1, 0.9), (0.9, 2)]:
            k = (s.phi > lo) & (s.phi <= hi)
            print(f"    phi in ({max(lo, 0):g}, {min(hi, 1):g}]: {k.sum()} points, rms of the difference in u_x "
                  f"{np.sqrt((ex[k] ** 2).mean()):.4f} um/s ({name}'s rms {np.sqrt((ux[k] ** 2).mean()):.4f}), "
                  f"its advective speed {advective(ex, ey, k):+.6f} um/s")


def steps(tol: float, dt_factor: float, duration_s: float, t_s: float) -> None:
    sc, _, s = orbit_state(t_s)
    num = replace(sc.numerics, stokes_method="cg", stokes_tol=tol, stokes_max_iter=2000,
                  dt_s=sc.numerics.dt_s * dt_factor)
    m = CellModel(sc.params, num, kernel="plain")
    sweep = int(round(s.sweep_step * m.sweep_steps / max(1, round(sc.numerics.face_sweep_steps))))
    st = State(s.phi.copy(), s.ux.copy(), s.uy.copy(), sweep_step=sweep)
    every = max(1, int(round(2.0 / num.dt_s)))
    t0 = time.perf_counter()
    info = None
    for i in range(int(round(duration_s / num.dt_s))):
        before = st.phi
        st, info = m.step(st)
        umax = info.max_speed_um_per_s
        if i % every == 0 or i < 4 or not np.isfinite(umax) or umax > 5:
            d = st.phi - before
            jd = np.unravel_index(np.abs(d).argmax(), d.shape)
            ju = np.unravel_index(np.hypot(st.ux, st.uy).argmax(), d.shape)
            print(f"  t {st.t_s:.3f} s (step {i + 1}): CG {info.stokes_iterations} iterations, max speed "
                  f"{umax:.4f} um/s at phi {before[ju]:.1e}; the step's largest change of phi "
                  f"{np.abs(d).max():.2e} at phi {before[jd]:.2f}; by wavenumber / Nyquist, the change "
                  f"of phi {spectrum(d)}, u_x {spectrum(st.ux)}", flush=True)
        if not np.isfinite(umax) or umax > 5:
            print(f"dt {num.dt_s:g} s, CG to {tol:g}: unstable, max speed {umax:.2f} um/s after "
                  f"{i + 1} steps ({time.perf_counter() - t0:.0f} s wall)")
            return
    print(f"dt {num.dt_s:g} s, CG to {tol:g}: {duration_s:g} s of model time, max speed "
          f"{info.max_speed_um_per_s:.4f} um/s at the end ({time.perf_counter() - t0:.0f} s wall)")


if __name__ == "__main__":
    a = sys.argv[1:]
    if a and a[0] == "compare":
        compare(float(a[1]) if len(a) > 1 else 200.0)
    elif a and a[0] == "steps" and len(a) >= 4:
        steps(float(a[1]), float(a[2]), float(a[3]), float(a[4]) if len(a) > 4 else 200.0)
    else:
        sys.exit(__doc__)
