"""The secant preconditioner of Newton-Krylov (cellwet.sim.secant) measured against none, MEM the
number of Jacobian-vector products it remembers (0: no preconditioner; cellwet's default 40):

    python3 docs/investigations/2026-12-24-secant-preconditioner.py nagumo
    python3 docs/investigations/2026-12-24-secant-preconditioner.py wave SCENE PRESET APPROACH_S MEM [packed] [stokes=K]
    python3 docs/investigations/2026-12-24-secant-preconditioner.py chamber MEM H [H ...]

``nagumo``: the Nagumo front of tests/sim/test_newton.py, MEM 0, 40 and 80. ``wave``:
:func:`cellwet.sim.newton.solve_travelling_wave` on a scene (no fallback), e.g.
``single_substrate standard 60 40`` or ``static_wetting draft 20 40``; on phi alone (its default),
or with ``packed`` on phi and the velocity; the map's Stokes count the scene's own (its default) or
K sweeps per step (``stokes=3``: the solver's count before 2026-12-24). ``chamber``: the unit
reading's mirror-symmetric 30/30 pN chamber, :func:`cellwet.sim.branches.solve_at` at each height in
turn (the first from a 60 s approach, each next from the last state), with ONE preconditioner shared
by every Newton solve of the scan (the pairs carried across passes and heights).
"""

import sys
import time
from pathlib import Path

import numpy as np

import cellwet.sim.branches as branches_module
import cellwet.sim.newton as newton_module
from cellwet.sim.secant import SecantPreconditioner


def _patch(module, make):
    """Every solve_fixed_point call of ``module`` gets ``make()`` as its preconditioner (this process)."""
    orig = newton_module.solve_fixed_point

    def patched(*a, **k):
        k["preconditioner"] = make()
        res = orig(*a, **k)
        print(f"   solve: {res.newton_iterations} Newton steps, {res.map_evaluations} maps, "
              f"||F||_inf {' -> '.join('%.1e' % r for r in res.residual_norms)}", flush=True)
        return res

    module.solve_fixed_point = patched


def nagumo() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "sim"))
    from test_newton import nagumo_map, nagumo_stepper

    x, step = nagumo_stepper(n=401, length=80.0, diffusion=1.0, a=0.25, dt=0.02)
    advance = nagumo_map(x, step, steps=50, dt=0.02)
    u0 = 0.5 * (1 - np.tanh((x - 30.0) / 4.0))
    for mem in (0, 40, 80):
        res = newton_module.solve_fixed_point(advance, u0, speed_tol=1e-6, residual_tol=1e-7, max_newton=10,
                                              preconditioner=SecantPreconditioner(mem))
        print(f"nagumo, memory {mem}: converged {res.converged}, {res.newton_iterations} Newton steps, "
              f"{res.map_evaluations} maps, speed {res.speed:.7f}")


def wave(scene_name: str, preset: str, approach_s: float, mem: int, phi_only: bool, stokes: int | None) -> None:
    from cellwet.sim.scene import build_scene

    _patch(newton_module, lambda: SecantPreconditioner(mem))
    out = newton_module.solve_travelling_wave(build_scene(scene_name, preset_name=preset), approach_s=approach_s,
                                              fallback=False, phi_only=phi_only, stokes_iterations=stokes)
    print(f"{scene_name} {preset}, {'phi alone' if phi_only else 'phi and velocity'}, "
          f"{out['stokes_iterations']} Stokes sweeps per step, memory {mem}: "
          f"speed {out['speed_um_per_s']:.6f} um/s, converged {out['converged']}, "
          f"{out['newton_iterations']} Newton steps, {out['map_evaluations']} maps, "
          f"Newton wall {out['newton_wall_s']:.1f} s, all {out['wall_s']:.1f} s ({out['message']})")


def chamber(mem: int, heights: list[float]) -> None:
    from cellwet.paper.readings import builtin_readings_path, read_readings

    shared = SecantPreconditioner(mem)
    _patch(branches_module, lambda: shared)
    sets = read_readings(builtin_readings_path())["unit"]["sets"]
    fam = branches_module.ChamberFamily(dict(sets), preset="standard", h_max_um=10.0, period_s=5.0, symmetric=True)
    x, xh = None, None
    for h in heights:
        t0 = time.perf_counter()
        x0 = branches_module.approach(fam, h, time_s=60.0 if x is None else 20.0, start=x, start_h_um=xh)
        p = branches_module.solve_at(fam, x0, h)
        print(f"chamber, memory {mem}, h = {h:g} um: speed {p.speed:.6f} um/s, {p.map_evaluations} maps "
              f"(solve_at's count), {time.perf_counter() - t0:.1f} s wall, remembered rank {shared.rank}", flush=True)
        x, xh = p.x, h


if __name__ == "__main__":
    what = sys.argv[1]
    if what == "nagumo":
        nagumo()
    elif what == "wave":
        extra = sys.argv[6:]
        counts = [int(a.split("=", 1)[1]) for a in extra if a.startswith("stokes=")]
        wave(sys.argv[2], sys.argv[3], float(sys.argv[4]), int(sys.argv[5]), "packed" not in extra,
             counts[0] if counts else None)
    elif what == "chamber":
        chamber(int(sys.argv[2]), [float(h) for h in sys.argv[3:]])
    else:
        raise SystemExit(f"unknown mode {what!r}: nagumo, wave or chamber")
