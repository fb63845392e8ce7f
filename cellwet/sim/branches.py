"""The chamber's steady states as branches in the chamber height h: symmetric and lopsided, stable
and unstable.

A cell in a chamber whose two faces are alike has a mirror-symmetric travelling state (equal
contacts) for every h; where that state is unstable to a mode odd under the mirror, the cell
settles on a lopsided state (one contact longer). Time-stepping finds only the stable one. Here:

- **the family of maps** (:class:`ChamberFamily`): the chamber's period map G(phi; h)
  (:class:`cellwet.sim.newton.ModelMap`: T seconds of the scene's own step in its co-moving
  frame, realigned to the box centre, phi alone the state), on a box that **stretches with h**:
  L_y = ``box_factor`` h on a fixed number of rows, the faces at L_y (1 -+ 1/box_factor) / 2. So
  the faces stay at the same place between rows at every h (a face's placement between rows moves
  the speed by up to +/-5% at ``standard``; on a fixed box it would put a wobble of period 2 dy in
  every curve) and the mirror y -> L_y - y maps the grid onto itself. The faces are not swept
  (a sweep has no mirror): the branches carry one placement's error, and their rows are finer
  than the figures' below h = 10 um (docs/continuation.md compares a 6 um state in both boxes);
- **the symmetric branch**: G composed with the projection on mirror-symmetric phi,
  ``P phi = (phi + M phi) / 2``, so Newton finds the symmetric state whether or not it is stable;
- **stability** (:func:`stability`): the leading multipliers of the full (unprojected) map by
  Arnoldi (:mod:`cellwet.sim.stability`), each mode classed odd or even under the mirror, and
  :func:`power_check`, the leading multiplier measured on the nonlinear map itself;
- **branches** (:func:`follow_branch`): pseudo-arclength continuation in h
  (:mod:`cellwet.sim.arclength`); ``cellwet branches`` scans heights by default
  (:mod:`cellwet.paper.branches`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from cellwet import CellwetError
from cellwet.sim import observables as obs
from cellwet.sim.arclength import Branch, BranchPoint, continue_branch
from cellwet.sim.newton import model_period_map, settle_velocity_start, solve_fixed_point
from cellwet.sim.secant import SecantPreconditioner
from cellwet.sim.stability import leading_eigenvalues

log = logging.getLogger(__name__)


def mirror(phi: np.ndarray) -> np.ndarray:
    """phi(L_y - y): row j onto row (ny - j) mod ny (:func:`cellwet.sim.geometry.face_positions`)."""
    ny = phi.shape[0]
    return phi[(ny - np.arange(ny)) % ny]


def odd_fraction(phi: np.ndarray) -> float:
    """||phi - M phi|| / (2 ||phi||): 0 for a mirror-symmetric field, 1 for an odd one."""
    n = float(np.linalg.norm(phi))
    return float(np.linalg.norm(phi - mirror(phi)) / (2 * n)) if n else 0.0


@dataclass
class ChamberFamily:
    """The period maps of one chamber (``sets``: the reading, the adhesions, any scene key) at any
    height h, on the stretched box of the module docstring, ``ny`` rows (default: the preset's
    row spacing at ``h_max_um``), maps over ``period_s``; ``symmetric`` projects on the mirror-
    symmetric states. Calling it, ``family(x, h)``, gives ``(G(x; h), v)``."""

    sets: dict
    preset: str = "standard"
    h_max_um: float = 10.0
    box_factor: float = 2.5
    ny: int | None = None
    period_s: float = 5.0
    velocity_sweeps: int = 100
    speed_guess_um_per_s: float = 0.04
    symmetric: bool = False
    _maps: dict = field(default_factory=dict, repr=False)
    _start: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.box_factor <= 1.5:
            raise CellwetError(f"branches: box_factor = {self.box_factor!r}; expected > 1.5 (the slabs are "
                               "(box_factor - 1) h / 2 thick and must hold the substrates' fields)")
        if self.ny is None:
            from cellwet.sim.params import preset

            dy = preset(self.preset).dy_um
            self.ny = 2 * int(math.ceil(self.box_factor * self.h_max_um / dy / 2))

    def with_symmetry(self, symmetric: bool) -> "ChamberFamily":
        """The same family with or without the projection (sharing the built maps and the velocity start)."""
        other = replace(self, symmetric=symmetric)
        other._maps = self._maps
        other._start = self._start
        return other

    def settle_velocity(self, x: np.ndarray, h_um: float, *, maps: int = 3) -> None:
        """Start every later map's Stokes iteration from the velocity at the end of the map of ``x``
        at h (:meth:`cellwet.sim.newton.ModelMap.velocity`), repeated ``maps`` times (each map's end
        the next one's start), after the start is reset to rest, so that it depends on x and h alone
        and not on the state the family saw before;
        called at each converged point, so the map is fixed (and smooth) during a Newton solve or an
        eigenvalue solve."""
        z = self.project(x) if self.symmetric else np.asarray(x, dtype=float)
        # from rest: the start is then a function of x and h alone (a start carried from another
        # state keeps that state's slow far-field flow, which gave spurious growth rates of +0.27 /s)
        g, _made = settle_velocity_start(replace(self.map_at(h_um), velocity_start=None), z, maps=maps)
        if g.velocity_start is None:
            self._start.pop("u", None)
        else:
            self._start["u"] = g.velocity_start

    def scene_sets(self, h_um: float) -> dict:
        box = self.box_factor * h_um
        return {**self.sets, "chamber_height_um": float(h_um), "chamber_start": "symmetric",
                "domain_y_um": box, "ny": int(self.ny), "substrate_thickness_um": 0.5 * (box - h_um)}

    def scene(self, h_um: float):
        from cellwet.sim.scene import build_scene

        return build_scene("chamber", preset_name=self.preset, sets=self.scene_sets(h_um))

    def map_at(self, h_um: float):
        key = round(float(h_um), 12)
        if key not in self._maps:
            if not 0 < h_um <= 4 * self.h_max_um:
                raise CellwetError(f"branches: chamber height {h_um!r} um out of (0, {4 * self.h_max_um:g}]")
            sc = self.scene(h_um)
            g = model_period_map(sc.params, sc.numerics, period_s=self.period_s,
                                 speed_guess_um_per_s=self.speed_guess_um_per_s)
            g = replace(g, phase_ref_um=0.5 * g.model.grid.lx_um, phi_only=True,
                        velocity_sweeps=int(self.velocity_sweeps))
            if len(self._maps) > 64:
                self._maps.pop(next(iter(self._maps)))
            self._maps[key] = g
        return self._maps[key]

    def project(self, x: np.ndarray) -> np.ndarray:
        phi = x.reshape(self.ny, -1)
        return (0.5 * (phi + mirror(phi))).ravel()

    def __call__(self, x: np.ndarray, h_um: float) -> tuple[np.ndarray, float]:
        g = replace(self.map_at(h_um), velocity_start=self._start.get("u"))
        if self.symmetric:
            gx, v = g(self.project(x))
            return self.project(gx), v
        return g(x)

    def observe(self, x: np.ndarray, h_um: float) -> dict:
        """H_eff, both contacts, their difference and the odd fraction of phi (state ``x`` at h)."""
        m = self.map_at(h_um).model
        phi = x.reshape(m.grid.shape)
        geo = m.geometry
        bottom = obs.contact_length(phi, m.grid, geo.bottom_y_um)
        top = obs.contact_length(phi, m.grid, geo.top_y_um)
        return {"effective_height_um": obs.effective_height(phi, m.grid, geo.chi_cells),
                "contact_bottom_um": bottom, "contact_top_um": top,
                "contact_difference_um": bottom - top, "odd_fraction": odd_fraction(phi),
                "pieces": obs.count_pieces(phi)}


def approach(family: ChamberFamily, h_um: float, *, time_s: float, start: np.ndarray | None = None,
             start_h_um: float | None = None, dt_s: float | None = None) -> np.ndarray:
    """phi after ``time_s`` of plain time-stepping at h (the scene's numerics on the family's box, at
    ``dt_s`` where given), from ``start`` (phi, with the velocity of the family's map) or the scene's
    symmetric bridge; the steady stop off. A start from the height ``start_h_um`` is carried onto h by
    :func:`cellwet.sim.continuation.map_phi` (y affine between the faces, which the stretched box
    already is, and x rescaled by h_src / h_dst so that the area is kept). (A given start is stepped
    at half the scene's dt: its first Stokes solves carry a transient flow that can exceed the CFL
    limit.) The approach only makes a start for Newton, whose map runs at the scene's own dt, so
    where its run stops unstable within its first second (the bridge's first steps at `accurate`
    under the reading `printed` exceed the advective CFL limit: 0.56 at h = 4 um) it is run again
    from its start at half the step, down to an eighth of the scene's; a later stop, or one at an
    eighth, is raised."""
    from cellwet.sim.model import CellModel, State
    from cellwet.sim.run import SimulationError, default_observers, run

    sc = family.scene(h_um)
    dt = dt_s if dt_s is not None else (sc.numerics.dt_s / 2 if start is not None else sc.numerics.dt_s)
    phi = None  # the start carried onto h, once (a retry at a smaller step starts from it again)
    if start is not None:
        # the family's map state: phi, its velocity (the map's Stokes start), the frame co-moving
        phi = np.asarray(start, dtype=float).reshape(sc.numerics.ny, sc.numerics.nx).copy()
        if start_h_um is not None and abs(start_h_um - h_um) > 1e-12:
            from cellwet.sim.continuation import map_phi

            src = family.scene(start_h_um)
            phi = map_phi(phi, src_params=src.params, src_numerics=src.numerics, dst_params=sc.params,
                          dst_numerics=sc.numerics)
    while True:
        model = CellModel(sc.params, replace(sc.numerics, max_time_s=float(time_s), dt_s=float(dt)))
        st = model.initial_state() if phi is None else State(phi.copy(), np.zeros_like(phi), np.zeros_like(phi))
        observers = [o for o in default_observers(model) if type(o).__name__ != "SteadyState"]
        try:
            st, _rec = run(model, st, observers)
        except SimulationError as exc:
            at = exc.state.t_s if exc.state is not None else 0.0
            if at > 1.0 + 1e-9 or dt <= sc.numerics.dt_s / 8 * (1 + 1e-9):
                raise
            log.info("branches: the approach at h = %.3f um stopped at t = %.2f s at dt %.3g s (%s); again "
                     "at dt %.3g s", h_um, at, dt, exc, dt / 2)
            dt /= 2
            continue
        return st.phi.ravel().copy()


def solve_at(family: ChamberFamily, x0: np.ndarray, h_um: float, *, residual_tol: float = 1e-4,
             max_newton: int = 8, retry_approach_s: float = 20.0) -> BranchPoint:
    """The steady state at h by Newton-Krylov from ``x0`` (refused where it does not converge): the
    map's velocity start settled at ``x0``, Newton, settled again at its answer, Newton again (the
    fixed point of the map whose Stokes iteration starts from the answer's own velocity). A pass that
    stalls is retried once from ``retry_approach_s`` of time-stepping from its best iterate."""
    x = family.project(x0) if family.symmetric else np.asarray(x0, dtype=float)
    calls = 0
    for _pass in range(2):
        for attempt in range(2):
            family.settle_velocity(x, h_um)
            # no secant preconditioner: shared between passes and heights it did not pay (docs/continuation.md)
            res = solve_fixed_point(lambda z: family(z, h_um), x, speed_tol=1.0, residual_tol=residual_tol,
                                    max_newton=max_newton, gmres_restart=30, gmres_max_restarts=2,
                                    preconditioner=SecantPreconditioner(0))
            calls += res.map_evaluations + 1
            if res.converged:
                break
            if attempt == 0:
                x = approach(family, h_um, time_s=retry_approach_s, start=res.x)
                x = family.project(x) if family.symmetric else x
        if not res.converged:
            raise CellwetError(f"branches: no steady state at h = {h_um:g} um from this start ({res.message})")
        x = res.x
    family.settle_velocity(x, h_um)
    return BranchPoint(res.x, float(h_um), res.speed, res.residual_norms[-1], res.newton_iterations, calls + 1)


@dataclass
class Stability:
    """The leading multipliers of the full map at a state, their growth rates (1/s), each mode's
    odd fraction, and the modes (phi's perturbations, real parts, on the grid; leading first)."""

    growth_rate_per_s: np.ndarray
    mu: np.ndarray
    odd_fraction: np.ndarray
    modes: np.ndarray
    map_evaluations: int
    vectors: np.ndarray | None = None  # Arnoldi's eigenvectors, complex, one column per multiplier

    @property
    def mode(self) -> np.ndarray:
        return self.modes[0]

    @property
    def stable(self) -> bool:
        return bool(self.growth_rate_per_s[0] < 0)


def stability(family: ChamberFamily, x: np.ndarray, h_um: float, *, count: int = 4, tol: float = 1e-3,
              fd_rel_step: float = 1e-6, seed: int = 0) -> Stability:
    """Arnoldi on the full (unprojected) map at ``x``: the ``count`` leading multipliers (module
    docstring), on the map as it stands (settle its velocity start at ``x`` first:
    :meth:`ChamberFamily.settle_velocity`). A symmetric state's modes are odd or even (odd fraction
    1 or 0); its symmetry-breaking instability is a leading odd mode with a positive rate."""
    full = family.with_symmetry(False)
    spec = leading_eigenvalues(lambda z: full(z, h_um), np.asarray(x, dtype=float), period_s=family.period_s,
                               count=count, tol=tol, fd_rel_step=fd_rel_step, seed=seed)
    modes = np.stack([np.real(spec.vectors[:, k]).reshape(family.ny, -1) for k in range(len(spec.mu))])
    odd = np.array([odd_fraction(m) for m in modes])
    return Stability(spec.growth_rate_per_s, spec.mu, odd, modes, spec.map_evaluations, spec.vectors)


def image(family: ChamberFamily, x: np.ndarray, h_um: float) -> np.ndarray:
    """``G(x)``: ``x`` mapped once by the unprojected map at h, the base point of the checks on the map
    (:func:`power_check`, :func:`pair_check`, :func:`odd_power_iteration`); compute it once per state
    and start (:meth:`ChamberFamily.settle_velocity`) and pass it to each."""
    return family.with_symmetry(False)(np.asarray(x, dtype=float).ravel(), h_um)[0]


def pair_check(family: ChamberFamily, x: np.ndarray, h_um: float, vector: np.ndarray, *,
               amplitude: float = 1e-4, g0: np.ndarray | None = None) -> tuple[complex, float]:
    """A complex pair of multipliers measured on the nonlinear map itself: for Arnoldi's eigenvector
    ``v = v_r + i v_i`` (J v = mu v), the plane of v_r and v_i is invariant, ``J [v_r v_i] = [v_r v_i] B``
    with B's eigenvalues mu and its conjugate. The map gives ``J v_r`` and ``J v_i`` by one-sided
    differences (``x + a v_r``, ``x + a v_i``, with ``a`` the amplitude of the larger part's largest
    entry); B is their least-squares fit on the plane. Returns B's eigenvalue of positive imaginary
    part and the fit's relative residual (near 0 where the plane is invariant on the map; an Arnoldi
    pair the map does not reproduce is not to be trusted). ``g0``: ``x``'s image under the unprojected
    map (:func:`image`), where the caller has it; else it is mapped here."""
    full = family.with_symmetry(False)
    v = np.asarray(vector).ravel()
    plane = np.stack([np.real(v), np.imag(v)], axis=1)
    scale = float(np.abs(plane).max())
    if scale == 0.0 or np.linalg.matrix_rank(plane) < 2:
        raise CellwetError("pair_check: the vector's real and imaginary parts span no plane (a real mode)")
    plane = plane / scale
    x = np.asarray(x, dtype=float).ravel()
    g0 = image(family, x, h_um) if g0 is None else g0
    images = np.stack([(full(x + amplitude * plane[:, j], h_um)[0] - g0) / amplitude for j in range(2)], axis=1)
    b, *_ = np.linalg.lstsq(plane, images, rcond=None)
    residual = float(np.linalg.norm(images - plane @ b) / max(np.linalg.norm(images), 1e-300))
    mu = np.linalg.eigvals(b)
    return complex(mu[np.argmax(mu.imag)]), residual


def power_check(family: ChamberFamily, x: np.ndarray, h_um: float, mode: np.ndarray, *, amplitude: float = 1e-4,
                maps: int = 2, g0: np.ndarray | None = None) -> float:
    """The multiplier of ``mode`` measured on the nonlinear map itself: ``x + a mode`` mapped
    ``maps`` times, the growth of its projection on the mode per map (last map). An Arnoldi
    multiplier that this does not reproduce is not to be trusted (a real mode only). ``g0`` as in
    :func:`pair_check`."""
    full = family.with_symmetry(False)
    m = np.asarray(mode, dtype=float).ravel()
    m = m / float(np.abs(m).max())
    g0 = image(family, x, h_um) if g0 is None else g0
    z, prev, ratio = np.asarray(x, dtype=float) + amplitude * m, amplitude, float("nan")
    for _ in range(int(maps)):
        z = full(z, h_um)[0]
        amp = float((z - g0) @ m / (m @ m))
        ratio, prev = amp / prev, amp
    return ratio


def odd_power_iteration(family: ChamberFamily, x: np.ndarray, h_um: float, mode: np.ndarray, *,
                        amplitude: float = 1e-4, maps: int = 20, g0: np.ndarray | None = None
                        ) -> tuple[float, float]:
    """The leading odd multiplier of a mirror-symmetric state ``x`` by power iteration on the map
    itself. The map commutes with the mirror M, so the odd part of a perturbation stays odd: from
    ``m_0`` (``mode``'s odd part), each map takes ``d_k = odd(G(x + a m_k) - G(x)) / a``,
    ``mu_k = ||d_k|| / ||m_k||`` and ``m_{k+1} = d_k / ||d_k||`` (``odd(p) = (p - M p) / 2``; the
    amplitude ``a`` is reset every map, so the iteration stays where the map is linear). Returns the
    last ``mu_k`` and its spread over the last three maps (``max |mu_k / mu_last - 1|``): a
    real leading odd multiplier has converged where the spread is small; a complex pair does not.
    ``g0`` as in :func:`pair_check`."""
    full = family.with_symmetry(False)
    x = np.asarray(x, dtype=float).ravel()
    shape = (family.ny, -1)

    def odd(p):
        p = p.reshape(shape)
        return (0.5 * (p - mirror(p))).ravel()

    m = odd(np.asarray(mode, dtype=float).ravel())
    norm = float(np.linalg.norm(m))
    if norm == 0.0:
        raise CellwetError("odd_power_iteration: the start has no odd part")
    m = m / norm
    g0 = image(family, x, h_um) if g0 is None else g0
    mus = []
    for _ in range(int(maps)):
        d = odd(full(x + amplitude * m, h_um)[0] - g0) / amplitude
        mu = float(np.linalg.norm(d))
        if not np.isfinite(mu) or mu == 0.0:
            raise CellwetError(f"odd_power_iteration: the map gave {mu} at h = {h_um:g} um")
        mus.append(mu)
        m = d / mu
    last = mus[-1]
    return last, float(max(abs(u / last - 1.0) for u in mus[-3:]))


def follow_branch(family: ChamberFamily, first: BranchPoint, second: BranchPoint, *, h_bounds: tuple[float, float],
                  ds: float = 0.4, steps: int = 40, residual_tol: float = 1e-4, merge_odd_fraction: float = 2e-3,
                  max_newton: int = 5, on_point=None) -> Branch:
    """Pseudo-arclength continuation in h from ``first`` towards and past ``second``, within
    ``h_bounds``. A lopsided branch (the family unprojected) stops where it meets the symmetric
    branch: its contact difference changes sign or its odd fraction falls below ``merge_odd_fraction``."""
    def merged(a: BranchPoint, b: BranchPoint) -> str | None:
        if family.symmetric:
            return None
        oa, ob = family.observe(a.x, a.lam), family.observe(b.x, b.lam)
        if ob["odd_fraction"] < merge_odd_fraction or oa["contact_difference_um"] * ob["contact_difference_um"] < 0:
            return f"met the symmetric branch between h = {a.lam:.3f} and {b.lam:.3f} um"
        return None

    def settled(point: BranchPoint) -> None:
        family.settle_velocity(point.x, point.lam)
        if on_point is not None:
            on_point(point)

    return continue_branch(family, first, second, ds=ds, steps=steps, lam_bounds=h_bounds, lam_scale=1.0,
                           residual_tol=residual_tol, stop=merged, on_point=settled, max_newton=max_newton)
