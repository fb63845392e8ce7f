"""Shorter ways to a steady state (issue 20), options measured against the plain run from the cap
(``cellwet bench --suite speed``; docs/performance.md, "Time to steady state"): two stages
(:func:`run_two_stage`, 1.39x less wall at equal accuracy) and a flatter initial cap
(:func:`cap_start`, measured not to pay).

:func:`run_two_stage`: the approach at a larger time step, then the scene's own step from there to
its steady-state rule. In the co-moving frame the steady state barely depends on dt (standard at
dt 1e-2 / 2e-2 / 5e-2 s: 0.1921 / 0.1924 / 0.1933 um/s, :data:`cellwet.sim.params.PRESETS`), and
the approach takes the same model time at any stable dt, so the first stage costs fewer steps;
the second stage, at the scene's dt, is what is reported, and it must itself pass the scene's
steady-state rule (at least 1.5 windows of model time), so the result is a time-stepped steady
state of the scene's own numerics.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from cellwet import CellwetError
from cellwet.sim import observables
from cellwet.sim.model import CellModel, State
from cellwet.sim.run import RunRecord, run


def run_two_stage(params, numerics, *, coarse_dt_factor: int = 2, coarse_steady_tol: float = 5e-3,
                  coarse_shape_tol: float = 1.25e-3, kernel: str = "auto"
                  ) -> tuple[CellModel, State, RunRecord, dict]:
    """Run to the steady state in two stages.

    Stage 1 runs at ``dt_s * coarse_dt_factor`` from the initial shape until a looser
    steady-state rule (``coarse_steady_tol``, ``coarse_shape_tol``; draft's) holds; stage 2
    continues from that state at ``dt_s`` with the scene's own rule. The face sweep's phase is
    carried over: stage 1's step ``j`` of ``N / f`` per period is stage 2's step ``f j`` of N.

    Returns
    -------
    model, state, record : the second stage's (its clock starts at 0 from stage 1's state)
    info : dict
        ``coarse_sim_time_s``, ``coarse_steps``, ``coarse_wall_s``, ``coarse_steady``,
        ``fine_wall_s``, ``wall_s`` (both stages).
    """
    f = int(coarse_dt_factor)
    if f != coarse_dt_factor or f < 1:
        raise CellwetError(f"coarse_dt_factor = {coarse_dt_factor!r}: expected a whole number >= 1")
    fine = CellModel(params, numerics, kernel=kernel)
    if fine.sweep_steps and fine.sweep_steps % f:
        raise CellwetError(f"coarse_dt_factor = {f}: the face sweep's {fine.sweep_steps} steps per "
                           "period are not a whole multiple of it")
    coarse_n = replace(numerics, dt_s=numerics.dt_s * f, steady_tol=coarse_steady_tol,
                       steady_shape_tol=coarse_shape_tol)
    coarse = CellModel(params, coarse_n, kernel=kernel)
    t0 = time.perf_counter()
    s1, r1 = run(coarse)
    t1 = time.perf_counter()
    start = State(s1.phi.copy(), s1.ux.copy(), s1.uy.copy(), sweep_step=s1.sweep_step * f)
    state, record = run(fine, start)
    t2 = time.perf_counter()
    record.wall_s = t2 - t1
    info = {"coarse_sim_time_s": s1.t_s, "coarse_steps": s1.step, "coarse_wall_s": t1 - t0,
            "coarse_steady": bool(r1.steady), "fine_wall_s": t2 - t1, "wall_s": t2 - t0}
    return fine, state, record, info


def cap_start(model: CellModel, *, contact_length_um: float) -> State:
    """A start state: the circular cap of area A0 whose contact length on the bottom face is
    ``contact_length_um`` (one substrate), instead of the cap at Young's angle.

    The steady crawler is much flatter than the Young cap it starts from (at standard, A = 20
    pN: contact length 22.5 against 17.4 um, H_eff 4.05 against 6.35 um). Measured not to pay:
    from a cap of the steady contact length (22.5 um) the steady-state rule held after 179.5 s of
    model time, from 21 um after 178 s, against 173.5 s from the Young cap, with the same steady
    speed to 0.03% (docs/performance.md, "Time to steady state"): the slow part of the approach
    is not the contact length. The angle is found by bisection (a flatter cap has a longer
    contact), the radius at each angle by bisection on the area, with the shape of
    :func:`cellwet.sim.geometry.initial_cell` (the base eps/4 inside the face).
    """
    from cellwet.sim.geometry import cap_profile

    geo = model.geometry_of(State(np.zeros(model.grid.shape), None, None))
    if geo.top_y_um is not None:
        raise CellwetError("cap_start: one substrate only (a chamber starts as a bridge)")
    g, p = model.grid, model.params
    eps = p.interface_width_um
    base = geo.bottom_y_um - 0.25 * eps

    def shape(theta):
        def area(r):
            return g.integrate(cap_profile(g, x_c=g.lx_um / 2, base_y=base, radius=r, angle_rad=theta, eps=eps))

        lo, hi = 0.5, 4.0 * max(g.lx_um, g.ly_um)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if area(mid) < p.area_um2 else (lo, mid)
        return cap_profile(g, x_c=g.lx_um / 2, base_y=base, radius=0.5 * (lo + hi), angle_rad=theta, eps=eps)

    def contact(theta):
        return observables.contact_length(shape(theta), g, geo.bottom_y_um)

    lo, hi = np.radians(10.0), np.radians(170.0)  # contact length falls as the angle rises
    if not contact(hi) <= contact_length_um <= contact(lo):
        raise CellwetError(f"cap_start: contact_length_um = {contact_length_um:g} um is outside what a cap "
                           f"of area {p.area_um2:g} um^2 can have ({contact(hi):.3g}-{contact(lo):.3g} um)")
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if contact(mid) > contact_length_um else (lo, mid)
    phi = shape(0.5 * (lo + hi)).astype(g.dtype)
    zeros = np.zeros_like(phi)
    return State(phi, zeros, zeros.copy())
