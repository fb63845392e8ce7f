"""The prototypes of 2026-12-24-stokes-lag.md: one steady run with the Stokes iteration changed.

    python3 docs/investigations/2026-12-24-stokes-lag.py SCENE [KEY=VALUE ...] [--warm up|down]
        [--triangle] [--omega W]

KEY=VALUE are the scene's overrides (``stokes_tol=1e-4``, ``face_sweep_period_s=40``, ...).
``--warm up|down``: each step's Stokes warm start translated in y by one sweep step (up: the way
phi and the faces move; down: the other way). ``--triangle``: the faces swept up over half the
period and back down over the other half (no roll-back), instead of up and rolled back.
``--omega W``: the preconditioner's drag ``xi0 = max(drag) / W`` (over-relaxation, W < 2).
``--cg-after T``: the scene's own numerics for T s of model time, then on from that state with
the KEY=VALUE overrides (e.g. ``stokes_method=cg stokes_tol=1e-3``).
``--mask P``: each step's Stokes warm start set to 0 where phi <= P (outside the cell).
``--scaled F``: the preconditioner scaled by phi, ``S^(-1/2) P^{-1} S^(-1/2)`` with
``S = max(phi, drag / xi0, F)`` (so that where phi is small a sweep is not too short).
``--arnoldi T``: after T s of model time, the 8 largest multipliers of one Richardson sweep,
``I - P^{-1} L``, at that state (scipy's eigs), and where each mode's weight lies in phi.
``--diagnose N``: instead of a run to the steady state, N steps and one more (with the overrides,
e.g. ``stokes_tol=1e-9 stokes_max_iter=400``): the last solve's sweeps, relative residual and
whether it converged, and where the velocity changed most from the step before.
``--periodic B``: each step's warm start ``u_(n-1) + B (u_(n-N) - u_(n-N-1))``, the change the same
sweep step made one period before; prints the mean relative residual of the warm start with and
without it (every 10th step after 150 s).
``--floor F``: the Stokes viscosity ``eta max(phi, F)`` (the plain step).
``--filter F``: the Stokes forcing's Fourier modes above F of Nyquist in x or y set to 0 (the plain
step).
Each option is a patch of this one model, not cellwet's: none was adopted.
"""

import sys
import time

import numpy as np

import cellwet.sim.model as cm
from cellwet.sim.model import CellModel, State
from cellwet.sim.results import summarise
from cellwet.sim.run import run
from cellwet.sim.scene import build_scene


def triangle(m: CellModel) -> None:
    n_steps = m.sweep_steps
    leg = n_steps // 2
    g = m.grid
    up = np.exp(-g.iky * (g.dy / leg))
    col = lambda a: np.ascontiguousarray(np.broadcast_to(a, (g.ny, 1))[:, 0])  # noqa: E731
    shifts = {True: (up, col(up)), False: (np.conj(up), col(np.conj(up)))}
    m.face_offset_um = lambda s: (s.sweep_step if s.sweep_step <= leg else n_steps - s.sweep_step) * g.dy / leg

    def advance(state):
        state.sweep_step = (state.sweep_step + 1) % n_steps

    m._advance_sweep = advance
    step = m.step

    def swept(state):
        m._sweep_shift_hat, column = shifts[state.sweep_step < leg]
        if m._fused is not None:
            m._fused.shift = column
        return step(state)

    m.step = swept


def masked(m: CellModel, threshold: float) -> None:
    step = m.step

    def cut(state):
        keep = state.phi > threshold
        state.ux = np.where(keep, state.ux, 0.0)
        state.uy = np.where(keep, state.uy, 0.0)
        return step(state)

    m.step = cut


def scaled(m: CellModel, floor: float) -> None:
    plain, xi0 = m.precond, float(m.drag.max())

    class Scaled:
        s = None

        def apply(self, rx, ry):
            zx, zy = plain.apply(self.s * rx, self.s * ry)
            return self.s * zx, self.s * zy

    m.precond = pre = Scaled()
    step = m.step

    def with_scale(state):
        _, drag = m._phase(state)
        pre.s = 1.0 / np.sqrt(np.maximum(np.maximum(state.phi, drag / xi0), floor))
        return step(state)

    m.step = with_scale


def warm(m: CellModel, direction: str) -> None:
    g = m.grid
    sh = m._sweep_shift_hat if direction == "up" else np.conj(m._sweep_shift_hat)
    step = m.step

    def shifted(state):
        state.ux = g.fft.irfft2(sh * g.fft.rfft2(state.ux), g.shape)
        state.uy = g.fft.irfft2(sh * g.fft.rfft2(state.uy), g.shape)
        return step(state)

    m.step = shifted


def periodic(m: CellModel, beta: float) -> None:
    """Each step's warm start u_(n-1) + beta (u_(n-N) - u_(n-N-1)): the change the same sweep step
    made one period before (on the periodic orbit the two changes are equal)."""
    step, recentre, advance = m.step, m._recentre, m._advance_sweep
    hist: dict = {}
    prev: list = []

    def roll(shift, axis):
        for k, (a, b) in hist.items():
            hist[k] = (np.roll(a, shift, axis=axis), np.roll(b, shift, axis=axis))
        prev[:] = [np.roll(a, shift, axis=axis) for a in prev]

    def rec(state, x_c):
        g = m.grid
        shift = int(round((x_c - 0.5 * g.lx_um) / g.dx))
        if shift:
            roll(-shift, 1)
        recentre(state, x_c)

    def adv(state):
        advance(state)
        if m.sweep_steps and state.sweep_step == 0:
            roll(-1, 0)

    m._recentre, m._advance_sweep = rec, adv

    def stepped(state):
        k = state.sweep_step
        prev[:] = [state.ux, state.uy]
        if k in hist and state.t_s > 150 and state.step % 10 == 0:
            r0 = m.solve_velocity(state, max_iter=1)[0].residual
            w = State(state.phi, state.ux + beta * hist[k][0], state.uy + beta * hist[k][1], state.t_s,
                      state.step, state.frame_offset_um, state.x_c_lab_um, state.sweep_step)
            r1 = m.solve_velocity(w, max_iter=1)[0].residual
            RES.append((r0, r1))
        if k in hist:
            state = State(state.phi, state.ux + beta * hist[k][0], state.uy + beta * hist[k][1], state.t_s,
                          state.step, state.frame_offset_um, state.x_c_lab_um, state.sweep_step)
        new, info = step(state)
        hist[k] = (new.ux - prev[0], new.uy - prev[1])
        return new, info

    m.step = stepped


RES: list = []


def filtered(m: CellModel, fraction: float) -> None:
    """The Stokes forcing F low-pass filtered: its Fourier modes with |k_x| or |k_y| above
    ``fraction`` of Nyquist set to 0 (2/3: the dealiasing rule); the plain step only."""
    g = m.grid
    kx = np.abs(np.fft.rfftfreq(g.nx) * 2)[None, :]
    ky = np.abs(np.fft.fftfreq(g.ny) * 2)[:, None]
    keep = ((kx <= fraction) & (ky <= fraction)).astype(float)
    forces = m.forces

    def smooth(*a, **k):
        fx, fy, area = forces(*a, **k)
        return g.real(keep * g.hat(fx)), g.real(keep * g.hat(fy)), area

    m.forces = smooth


def floored(m: CellModel, floor: float) -> None:
    """The Stokes viscosity ``eta max(phi, floor)`` instead of ``eta max(phi, 0)`` (the plain step)."""
    from cellwet.sim.stokes import StokesOperator

    nu = m.params.viscosity_pN_s_per_um
    m.operator = lambda phi, drag=None: StokesOperator(m.grid, nu * np.maximum(phi, floor),
                                                       m.drag if drag is None else drag)


def diagnose(m: CellModel, steps: int) -> None:
    s = m.initial_state()
    for _ in range(steps):
        s, info = m.step(s)
    before = s.ux.copy()
    s, info = m.step(s)
    change = np.abs(s.ux - before)
    iy, ix = np.unravel_index(change.argmax(), change.shape)
    rows = change.max(axis=1) / np.abs(s.ux).max()
    print(f"after {steps + 1} steps: {info.stokes_iterations} sweeps, relative residual "
          f"{info.stokes_residual:.2g}, converged {info.stokes_converged}; the largest change of u_x "
          f"from the step before, {change.max() / np.abs(s.ux).max():.2%} of max |u_x|, at row {iy}, "
          f"column {ix}, where phi = {s.phi[iy, ix]:.2g}; per row {rows.min():.2%} to {rows.max():.2%}")


def sweep_modes(scene: str, sets: dict, t_s: float) -> None:
    from scipy.sparse.linalg import LinearOperator, eigs

    sc = build_scene(scene, preset_name="standard", sets={**sets, "max_time_s": t_s, "steady_window_s": 1e3})
    m = CellModel(sc.params, sc.numerics)
    s, _ = run(m)
    _, drag = m._phase(s)
    op, pre = m.operator(s.phi, drag), m.precond
    shape = m.grid.shape
    n = shape[0] * shape[1]

    def sweep(v):
        ux, uy = v[:n].reshape(shape), v[n:].reshape(shape)
        dx, dy = pre.apply(*op.apply(ux, uy))
        return np.concatenate([(ux - dx).ravel(), (uy - dy).ravel()])

    vals, vecs = eigs(LinearOperator((2 * n, 2 * n), matvec=sweep, dtype=float), k=8, which="LM",
                      maxiter=5000, tol=1e-6)
    for i in np.argsort(-np.abs(vals)):
        w = (vecs[:n, i].real ** 2 + vecs[n:, i].real ** 2).reshape(shape)
        w /= w.sum()
        print(f"multiplier {vals[i].real:.6f}: weight where phi > 0.5 {w[s.phi > 0.5].sum():.2f}, "
              f"1e-3 < phi <= 0.5 {w[(s.phi > 1e-3) & (s.phi <= 0.5)].sum():.2f}, phi <= 1e-3 "
              f"{w[s.phi <= 1e-3].sum():.2f}")


def main(argv):
    scene, rest = argv[0], argv[1:]
    opts = {"--warm": None, "--omega": 1.0, "--triangle": False, "--cg-after": None, "--diagnose": None,
            "--mask": None, "--arnoldi": None, "--scaled": None, "--periodic": None,
            "--filter": None, "--floor": None}
    sets = {}
    i = 0
    while i < len(rest):
        a = rest[i]
        if a == "--triangle":
            opts[a] = True
        elif a in opts:
            opts[a] = rest[i + 1]
            i += 1
        else:
            k, v = a.split("=")
            sets[k] = v if k == "stokes_method" else float(v)
        i += 1
    for k in ("stokes_max_iter",):
        if k in sets:
            sets[k] = int(sets[k])
    sc = build_scene(scene, preset_name="standard", sets=sets)
    omega = float(opts["--omega"])
    if omega != 1.0:
        make = cm.stokes_preconditioner
        cm.stokes_preconditioner = lambda grid, params, numerics, *, xi0: make(grid, params, numerics, xi0=xi0 / omega)
    m = CellModel(sc.params, sc.numerics)
    start = None
    if opts["--cg-after"]:
        first = build_scene(scene, preset_name="standard",
                            sets={k: v for k, v in sets.items() if not k.startswith("stokes_")}
                            | {"max_time_s": float(opts["--cg-after"]), "steady_window_s": 1e3})
        s1, _ = run(CellModel(first.params, first.numerics))
        start = State(s1.phi.copy(), s1.ux.copy(), s1.uy.copy(), sweep_step=s1.sweep_step)
    if opts["--triangle"]:
        triangle(m)
    if opts["--warm"]:
        warm(m, opts["--warm"])
    if opts["--periodic"]:
        periodic(m, float(opts["--periodic"]))
    if opts["--mask"]:
        masked(m, float(opts["--mask"]))
    if opts["--scaled"]:
        m = CellModel(sc.params, sc.numerics, kernel="plain")  # its sweep takes the preconditioner as given
        scaled(m, float(opts["--scaled"]))
    if opts["--floor"]:
        m = CellModel(sc.params, sc.numerics, kernel="plain")  # the fused step builds its own viscosity
        floored(m, float(opts["--floor"]))
    if opts["--filter"]:
        m = CellModel(sc.params, sc.numerics, kernel="plain")  # the fused step computes its own forces
        filtered(m, float(opts["--filter"]))
    if opts["--diagnose"]:
        diagnose(m, int(opts["--diagnose"]))
        return
    if opts["--arnoldi"]:
        sweep_modes(scene, sets, float(opts["--arnoldi"]))
        return
    t0 = time.perf_counter()
    state, record = run(m, start)
    record.wall_s = time.perf_counter() - t0
    r = summarise(m, state, record, sc)
    print(f"{scene} {sets} warm={opts['--warm']} triangle={opts['--triangle']} omega={omega}: "
          f"v {r['speed_um_per_s']:.6f} um/s, H_eff {r['effective_height_um']:.4f} um, steady {record.steady} "
          f"at {state.t_s:.1f} s, {record.wall_s:.1f} s wall, {r['stokes_iterations_per_step']:.2f} sweeps per step")
    if RES:
        r = np.array(RES)
        print(f"warm start's relative residual, mean of {len(r)} steps after 150 s: u_(n-1) {r[:, 0].mean():.3e}, "
              f"with the period's change {r[:, 1].mean():.3e}")


if __name__ == "__main__":
    main(sys.argv[1:])
