"""A direct steady solver: travelling waves (relative equilibria) by Newton-Krylov on the step map.

A travelling wave of speed v is a state x (phi, or phi and the velocity: :class:`ModelMap`) that
the time-stepper S_T carries over a time T into itself shifted by v T. With the shift R (a
translation in x that puts the centre of mass of S_T(x) back where x had it; the phase condition)
the wave is a zero of

    F(x) = G(x) - x,    G(x) = R[S_T(x)],    v = (X_lab(S_T(x)) - X_lab(x)) / T,

where X_lab is the lab position of the centre of mass (the grid's travel, ``State.frame_offset_um``,
plus the centre of mass on the grid). The pieces are kept apart:

- the map (:func:`model_period_map`): G and v by the scene's own time-stepper (N = T/dt steps of
  :meth:`cellwet.sim.model.CellModel.step` in its co-moving frame; T whole face-sweep periods,
  after which the sweep's geometry is back where it started, so G's fixed point is the swept
  run's periodic orbit). The Stokes iteration runs exactly ``stokes_max_iter`` sweeps per step
  (tolerance 0) so that G is a smooth function of x. With the faces fixed a fixed point of the step
  (u_{k+1} = u_k) solves the Stokes equation exactly whatever that count; on a swept orbit it does
  not, and the count is part of the numerics whose steady state G's fixed point is
  (:func:`solve_travelling_wave` takes the scene's own);
- the operator (:func:`jacobian_operator`): J v = (G(x + h v) - G(x)) / h, a
  ``scipy.sparse.linalg.LinearOperator`` (no matrix is formed), shared with
  :mod:`cellwet.sim.stability`;
- the solver (:func:`solve_fixed_point`): inexact Newton, ``(I - J) dx = F(x)`` by GMRES to a
  forcing tolerance (:func:`cellwet.sim.krylov.gmres`: one map per iteration, none for its
  residual), with a backtracking line search. The map over a period is itself the
  preconditioner of the time-stepper's stiffness (its fast modes are damped away, so ``I - J`` is
  the identity but for the slow modes); what GMRES spends its iterations on is finding the slow
  modes, and :class:`cellwet.sim.secant.SecantPreconditioner` remembers the ones an earlier
  Newton step found (right preconditioning by the Jacobian-vector products GMRES already made).

The stopping rule is the steady rule's (``Numerics.steady_tol`` on the speed): the speed of the
map changed by less than ``speed_tol |v| + speed_floor`` from one Newton iterate to the next and
``||F||_inf`` is below ``residual_tol``. Where Newton does not converge,
:func:`solve_travelling_wave` falls back to time-stepping from its best iterate and says so.
Branches (pseudo-arclength continuation in a parameter): :mod:`cellwet.sim.arclength`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from scipy.sparse.linalg import LinearOperator

from cellwet import CellwetError
from cellwet.sim import observables as obs
from cellwet.sim.krylov import gmres
from cellwet.sim.linesearch import backtrack
from cellwet.sim.secant import SecantPreconditioner

# x -> (G(x), v): the realigned map over T and the speed it measured
PeriodMap = Callable[[np.ndarray], tuple[np.ndarray, float]]


@dataclass
class FixedPointResult:
    """What :func:`solve_fixed_point` found: the state ``x`` (the best iterate), its speed, and
    the history (``residual_norms``: ``||F||_inf`` per Newton iterate, ``speeds`` likewise)."""

    x: np.ndarray
    speed: float
    converged: bool
    message: str
    newton_iterations: int = 0
    map_evaluations: int = 0
    residual_norms: list[float] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)


class _Counted:
    """A period map that counts its evaluations."""

    def __init__(self, advance: PeriodMap):
        self.advance = advance
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        return self.advance(x)


def jacobian_operator(advance: PeriodMap, x: np.ndarray, gx: np.ndarray, *,
                      fd_rel_step: float = 1e-6) -> LinearOperator:
    """J v = (G(x + h v) - G(x)) / h, the Jacobian of the period map at ``x`` (``gx`` = G(x)) by
    a one-sided finite difference with ``h = fd_rel_step max(1, ||x||) / ||v||`` (2-norms)."""
    xn = max(1.0, float(np.linalg.norm(x)))

    def matvec(v):
        v = np.asarray(v, dtype=float).ravel()
        vn = float(np.linalg.norm(v))
        if vn == 0.0:
            return np.zeros_like(v)
        h = fd_rel_step * xn / vn
        return (advance(x + h * v)[0] - gx) / h

    return LinearOperator((x.size, x.size), matvec=matvec, dtype=float)


def solve_fixed_point(advance: PeriodMap, x0: np.ndarray, *, speed_tol: float, speed_floor: float = 0.0,
                      residual_tol: float = 1e-4, max_newton: int = 8, gmres_restart: int = 30,
                      gmres_max_restarts: int = 1, forcing: float = 1e-2, fd_rel_step: float = 1e-6,
                      preconditioner: SecantPreconditioner | None = None) -> FixedPointResult:
    """A zero of F(x) = G(x) - x by inexact Newton-Krylov (module docstring).

    Each Newton step solves ``(I - J) dx = G(x) - x`` (J: :func:`jacobian_operator`) by GMRES to
    the relative residual ``forcing``, then takes the longest of ``1, 1/2, 1/4, 1/8`` of ``dx`` that
    lowers ``||F||_2``, the merit function whose descent direction the Newton step is
    (:func:`cellwet.sim.linesearch.backtrack`). It stops
    converged when ``||F||_inf <= residual_tol`` and the speed
    changed by at most ``speed_tol |v| + speed_floor`` since the previous iterate; it gives up
    after ``max_newton`` steps, or when no step lowers the residual.

    ``preconditioner``: the :class:`cellwet.sim.secant.SecantPreconditioner` that remembers the
    Jacobian-vector products of the earlier GMRES solves (right preconditioning); give one to share
    it between calls (the points of a branch), ``SecantPreconditioner(0)`` for none; default: a new
    one for this call (the Newton steps share it)."""
    pre = SecantPreconditioner() if preconditioner is None else preconditioner
    g = _Counted(advance)
    x = np.array(x0, dtype=float).ravel()
    gx, v = g(x)
    f = gx - x
    res = [float(np.abs(f).max())]
    merit = float(np.linalg.norm(f))
    speeds = [v]
    best = (res[0], x, v)
    message = f"not converged after {max_newton} Newton steps"
    converged = False
    k = 0
    for k in range(1, max_newton + 1):
        jac = jacobian_operator(g, x, gx, fd_rel_step=fd_rel_step)
        dx = _preconditioned_gmres(jac, f, pre, rtol=forcing, restart=gmres_restart, maxiter=gmres_max_restarts)
        def trial(lam, x=x, dx=dx):
            xt = x + lam * dx
            gt, vt = g(xt)
            ft = gt - xt
            return float(np.linalg.norm(ft)), (xt, gt, ft, vt)

        taken = backtrack(trial, merit)
        if taken is None:
            message = f"no Newton step lowered the residual (||F||_2 = {merit:.3g}) at step {k}"
            break
        (xt, gt, ft, vt), mt = taken
        dv = abs(vt - v)
        rt = float(np.abs(ft).max())
        x, gx, f, v, merit = xt, gt, ft, vt, mt
        res.append(rt)
        speeds.append(v)
        if rt < best[0]:
            best = (rt, x, v)
        if rt <= residual_tol and dv <= speed_tol * abs(v) + speed_floor:
            converged = True
            message = (f"converged after {k} Newton steps: ||F||_inf {rt:.2e} (tol {residual_tol:g}), the "
                       f"speed changed {dv:.2e} (tol {speed_tol:g} |v| + {speed_floor:g})")
            break
    r, xb, vb = best
    return FixedPointResult(xb, vb, converged, message, k, g.calls, res, speeds)


def _preconditioned_gmres(jac: LinearOperator, f: np.ndarray, pre: SecantPreconditioner, *, rtol: float,
                          restart: int, maxiter: int) -> np.ndarray:
    """``(I - J) dx = f`` by GMRES on ``(I - J) P^{-1}`` (right preconditioning, P frozen for the
    solve), each product recorded as a pair of ``pre``; returns dx."""
    pre.freeze()

    def matvec(w):
        s = pre.solve(w)
        ks = s - jac.matvec(s)
        pre.record(s, ks)
        return ks

    return pre.solve(gmres(matvec, f, rtol=rtol, restart=restart, max_restarts=maxiter).x)


# the model's map --------------------------------------------------------------------------------
def shift_x(a: np.ndarray, shift_um: float, *, lx_um: float) -> np.ndarray:
    """``a(x - s)`` on a periodic box of length ``lx_um``: each row moved by ``s = shift_um`` in +x
    by the exact spectral translation ``a_hat exp(-i k s)`` (a whole number of cells is a roll)."""
    n = a.shape[-1]
    k = 2 * np.pi * np.fft.rfftfreq(n, d=lx_um / n)
    phase = np.exp(-1j * k * shift_um)
    if n % 2 == 0:
        phase[-1] = np.cos(k[-1] * shift_um)  # the Nyquist mode stays real
    return np.fft.irfft(np.fft.rfft(a, axis=-1) * phase, n=n, axis=-1)


@dataclass(frozen=True)
class ModelMap:
    """The scene's period map on the packed vector ``z = [phi, u_x / u_scale, u_y / u_scale]``
    (``u_scale`` in um/s makes the velocity's entries of the same order as phi's), or, with
    ``phi_only``, on ``z = phi`` alone, the velocity made from phi at the start of each map
    (:meth:`velocity`: ``velocity_sweeps`` Stokes sweeps from ``velocity_start``).

    ``phase_ref_um``: where the phase condition puts the centre of mass of G(z) (None: where z
    had it). A fixed reference removes the translation family (G(z shifted) = G(z), so the neutral
    multiplier mu = 1 of the translation becomes 0 and each travelling wave is one isolated fixed
    point); with None the map commutes with translations and keeps mu = 1.
    ``phi_only`` removes the velocity's own slow modes: in the Stokes warm start the velocity where
    phi = 0 relaxes over thousands of seconds (multipliers just below 1) although it moves nothing,
    and Arnoldi would spend its iterations on them."""

    model: object
    steps: int
    u_scale_um_per_s: float
    speed_guess_um_per_s: float
    phase_ref_um: float | None = None
    phi_only: bool = False
    velocity_sweeps: int = 100
    velocity_start: tuple | None = None

    @property
    def period_s(self) -> float:
        return self.steps * self.model.numerics.dt_s

    def pack(self, phi, ux=None, uy=None) -> np.ndarray:
        if self.phi_only:
            return np.array(phi, dtype=float).ravel()
        s = self.u_scale_um_per_s
        return np.concatenate([np.ravel(phi), np.ravel(ux) / s, np.ravel(uy) / s])

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi and the velocity of ``z`` (with ``phi_only`` the velocity solved from phi)."""
        shape = self.model.grid.shape
        n = shape[0] * shape[1]
        if self.phi_only:
            phi = np.asarray(z[:n], dtype=float).reshape(shape)
            return (phi, *self.velocity(phi))
        s = self.u_scale_um_per_s
        return (z[:n].reshape(shape), z[n:2 * n].reshape(shape) * s, z[2 * n:].reshape(shape) * s)

    def velocity(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Stokes velocity of phi: ``velocity_sweeps`` sweeps of the scene's iteration from
        ``velocity_start`` (a fixed pair of fields; rest where None), a fixed count from a fixed start,
        so that the map stays a smooth function of phi."""
        from cellwet.sim.model import State

        if self.velocity_start is None:
            ux0 = np.zeros_like(phi)
            uy0 = np.zeros_like(phi)
        else:
            ux0, uy0 = (np.array(a, dtype=float).reshape(phi.shape) for a in self.velocity_start)
        res, *_ = self.model.solve_velocity(State(phi, ux0, uy0), tol=1e-300, max_iter=self.velocity_sweeps)
        return res.ux, res.uy

    def state(self, z: np.ndarray):
        """The model state of ``z``: clock, frame and sweep at 0, the frame moving at the speed guess."""
        from cellwet.sim.model import State

        phi, ux, uy = self.unpack(z)
        xc = obs.centre_of_mass_x(phi, self.model.grid)
        return State(phi.copy(), ux.copy(), uy.copy(), 0.0, 0, 0.0,
                     xc - self.speed_guess_um_per_s * self.model.numerics.dt_s, 0)

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        out, v, _fields = self.advance(z)
        return out, v

    def advance(self, z: np.ndarray) -> tuple[np.ndarray, float, tuple | None]:
        """G(z), the speed, and the realigned end state's (phi, u_x, u_y) (None where it failed)."""
        m = self.model
        g = m.grid
        if not np.isfinite(z).all():
            return np.full_like(z, np.nan), float("nan"), None
        st = self.state(z)
        xc0 = obs.centre_of_mass_x(st.phi, g)
        try:
            with np.errstate(all="ignore"):
                for _ in range(self.steps):
                    st, _info = m.step(st)
        except (ValueError, OverflowError, FloatingPointError):  # a state the step cannot advance
            return np.full_like(z, np.nan), float("nan"), None
        if not np.isfinite(st.phi).all():
            return np.full_like(z, np.nan), float("nan"), None
        xc1 = obs.centre_of_mass_x(st.phi, g)
        v = (xc1 + st.frame_offset_um - xc0) / self.period_s
        back = (xc0 if self.phase_ref_um is None else self.phase_ref_um) - xc1
        fields = tuple(shift_x(a, back, lx_um=g.lx_um) for a in (st.phi, st.ux, st.uy))
        return self.pack(*fields), float(v), fields


def settle_velocity_start(gmap: ModelMap, z: np.ndarray, *, maps: int) -> tuple[ModelMap, int]:
    """``gmap`` with its velocity start settled at ``z``: ``maps`` maps of ``z``, each from the
    velocity the one before ended with (from ``gmap.velocity_start`` first), so that the start
    depends on ``z`` and not on the states mapped before. Stops at a map that fails. Returns the
    settled map and the number of maps made."""
    made = 0
    for _ in range(int(maps)):
        _gz, _v, fields = gmap.advance(z)
        made += 1
        if fields is None:
            break
        gmap = replace(gmap, velocity_start=(fields[1], fields[2]))
    return gmap, made


def newton_numerics(numerics, *, stokes_iterations: int = 3):
    """The scene's numerics with the Stokes iteration at a fixed count per step (tolerance 0:
    every step runs ``stokes_iterations`` sweeps, at most the scene's ``stokes_max_iter``), so
    that the period map is smooth in x (a stopping rule makes it jump where the count changes)."""
    return replace(numerics, stokes_tol=1e-300, stokes_max_iter=min(int(stokes_iterations), numerics.stokes_max_iter))


def model_period_map(params, numerics, *, periods: int = 1, speed_guess_um_per_s: float = 0.0,
                     u_scale_um_per_s: float = 0.05, period_s: float | None = None,
                     stokes_iterations: int = 3) -> ModelMap:
    """The period map of a scene (:class:`ModelMap`) over ``periods`` face-sweep periods (or, without
    a sweep, ``period_s``, default 10 s, in whole steps), on :func:`newton_numerics`."""
    from cellwet.sim.model import CellModel

    if params.oscillation_period_s:
        raise CellwetError("newton: an oscillating protrusion has no travelling wave; use time-stepping")
    if numerics.frame != "comoving":
        raise CellwetError(f"newton: numerics frame = {numerics.frame!r}; the travelling-wave solve "
                           "needs frame = comoving")
    model = CellModel(params, newton_numerics(numerics, stokes_iterations=stokes_iterations))
    steps = (model.sweep_steps * int(periods) if model.sweep_steps
             else max(1, int(round((period_s or 10.0) / numerics.dt_s))))
    return ModelMap(model, steps, float(u_scale_um_per_s), float(speed_guess_um_per_s))


def solve_travelling_wave(scene, *, approach_s: float = 40.0, start=None, periods: int = 1,
                          residual_tol: float = 2e-4, max_newton: int = 6, gmres_restart: int = 20,
                          fallback: bool = True, phi_only: bool = True, settle_maps: int = 1,
                          velocity_sweeps: int = 100, stokes_iterations: int | None = None) -> dict:
    """The scene's travelling wave by Newton-Krylov, from the state after ``approach_s`` of plain
    time-stepping (from ``start``, a :class:`cellwet.sim.model.State`, or the initial shape), with
    the steady rule's tolerance on the speed (:func:`solve_fixed_point`). Where Newton does not
    converge and ``fallback`` is set, the scene is time-stepped to its steady rule from Newton's
    best iterate. Returns ``speed_um_per_s``, ``method`` ("newton" or "time-stepping ..."),
    ``converged``, ``message``, ``wall_s``, the counts (``map_evaluations`` counts the settling
    maps too), ``state`` (the model State) and the time-stepped ``summary`` where it fell back.

    ``phi_only`` (the default): Newton on phi alone (:class:`ModelMap`), each map's velocity made by
    ``velocity_sweeps`` Stokes sweeps from a fixed start, that start settled by ``settle_maps``
    maps of the approach's end state from the approach's own velocity (each map's end velocity the
    next one's start; the chamber's branches settle likewise, three maps from rest, since their
    states are carried between heights). One map is the default: at one substrate (A = 10, 20, 40
    pN) and in the 6 um chamber it gave the time-stepped speed as nearly as three (within 0.02% of
    three's, and three did not converge at 40 pN; docs/continuation.md). The velocity's own slow
    modes (where phi = 0 it relaxes over thousands of seconds and moves nothing) are then not
    unknowns: at one substrate, A = 20 pN, GMRES needed a quarter of the map evaluations
    (docs/continuation.md). False: Newton on phi and the velocity.

    ``stokes_iterations``: the map's fixed count of Stokes sweeps per step (:func:`newton_numerics`).
    None (the default): the scene's own mean count per step over one more period of time-stepping
    after the approach, rounded (at least 1, at most ``stokes_max_iter``), so that the solve finds the
    steady state of the scene's own numerics as nearly as a fixed count can (``standard``: about 1.1
    sweeps per step, so 1). Reported as ``stokes_iterations``."""
    from cellwet.sim.model import CellModel, State
    from cellwet.sim.results import run_scene
    from cellwet.sim.run import run

    for name, value, least in (("stokes_iterations", stokes_iterations, 1), ("velocity_sweeps", velocity_sweeps, 1),
                               ("settle_maps", settle_maps, 0), ("max_newton", max_newton, 1),
                               ("gmres_restart", gmres_restart, 1), ("periods", periods, 1)):
        if value is not None and (isinstance(value, bool) or int(value) != value or value < least):
            raise CellwetError(f"newton: {name} = {value!r}; expected a whole number >= {least}")
    if not (np.isfinite(approach_s) and approach_s >= 0):
        raise CellwetError(f"newton: approach_s = {approach_s!r}; expected a finite number of seconds >= 0")
    t0 = time.perf_counter()
    n = scene.numerics
    approach = replace(n, max_time_s=max(approach_s, n.dt_s))
    plain = CellModel(scene.params, approach)
    begin = start.copy() if start is not None else plain.initial_state()
    begin.t_s, begin.step = 0.0, 0
    from cellwet.sim.run import default_observers

    observers = [o for o in default_observers(plain) if type(o).__name__ != "SteadyState"]
    state, rec = run(plain, begin, observers)
    v_guess = float(rec.samples[-1].speed_um_per_s) if len(rec.samples) > 1 else 0.0
    u_scale = max(float(np.abs(state.ux).max()), float(np.abs(state.uy).max()), 1e-3)
    # the map starts at sweep step 0: carry the approach to the end of its sweep period
    while plain.sweep_steps and state.sweep_step:
        state, _ = plain.step(state)
    if stokes_iterations is None:  # the scene's own count over one more period (whole sweeps, or 10 s)
        steps = plain.sweep_steps * int(periods) or max(1, int(round(10.0 / n.dt_s)))
        total = 0
        for _ in range(steps):
            state, info = plain.step(state)
            total += info.stokes_iterations
        stokes_iterations = int(min(max(1, round(total / steps)), n.stokes_max_iter))
    gmap = model_period_map(scene.params, n, periods=periods, speed_guess_um_per_s=v_guess,
                            u_scale_um_per_s=u_scale, stokes_iterations=int(stokes_iterations))
    t_newton = time.perf_counter()
    settled = 0
    if phi_only:
        gmap = replace(gmap, phi_only=True, velocity_sweeps=int(velocity_sweeps),
                       velocity_start=(state.ux.copy(), state.uy.copy()))
        x0 = gmap.pack(state.phi)
        gmap, settled = settle_velocity_start(gmap, x0, maps=settle_maps)
    else:
        x0 = gmap.pack(state.phi, state.ux, state.uy)
    res = solve_fixed_point(gmap, x0, speed_tol=n.steady_tol, speed_floor=0.0, residual_tol=residual_tol,
                            max_newton=max_newton, gmres_restart=gmres_restart)
    out = {"speed_um_per_s": res.speed, "converged": res.converged, "message": res.message,
           "newton_iterations": res.newton_iterations, "map_evaluations": res.map_evaluations + settled,
           "phi_only": bool(phi_only), "stokes_iterations": int(gmap.model.numerics.stokes_max_iter),
           "period_s": gmap.period_s, "residual_norms": res.residual_norms, "speeds": res.speeds,
           "approach_s": state.t_s, "approach_wall_s": t_newton - t0,
           "newton_wall_s": time.perf_counter() - t_newton, "method": "newton"}
    phi, ux, uy = gmap.unpack(res.x)
    out["state"] = State(phi, ux, uy)
    if not res.converged and fallback:
        model, st, record, summary = run_scene(scene, State(phi, ux, uy))
        out.update(method=f"time-stepping (newton: {res.message})", speed_um_per_s=summary["speed_um_per_s"],
                   summary=summary, state=st)
    out["wall_s"] = time.perf_counter() - t0
    return out
