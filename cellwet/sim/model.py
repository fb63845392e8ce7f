"""The problem: a scene's fields and terms assembled into one time step.

A step (paper, Numerical Methods) takes phi^n and the previous velocity, computes the forces of
the terms the scene switches on, solves the Stokes equation for u^n (warm-started from u^{n-1}),
and advances phi, in the lab frame or in the frame moving with the cell
(:meth:`CellModel.frame_velocity`). The cell is kept near the box centre by exact whole-cell rolls
of the periodic fields; the rolled distance and the frame's travel are added back to the lab
position. With a face sweep (:meth:`CellModel.face_offset_um`) the substrates and the cell are
carried upward across one row per period, then rolled back by that row.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from cellwet import CellwetError
from cellwet.sim import observables
from cellwet.sim.geometry import build_geometry, face_positions, initial_cell, polarity_field
from cellwet.sim.grid import FaceRefinedAxis, Grid, ScipyFFT
from cellwet.sim.kernel import FusedStep, fused_supported
from cellwet.sim.params import Numerics, PhysicalParams
from cellwet.sim.phasefield import PhiStepper, phi_derivatives, phi_rate
from cellwet.sim.stokes import (MAPPED_ROWS_PHITILDE, MappedRowsPreconditioner,
                                SpectralPreconditioner, StokesOperator, solve_cg, solve_richardson)
from cellwet.sim.terms.active import active_stress, oscillation_amplitude
from cellwet.sim.terms.adhesion import adhesion_potential
from cellwet.sim.terms.area import area_potential
from cellwet.sim.terms.friction import drag_coefficient
from cellwet.sim.terms.tension import tension_potential


# the step's implementations, fastest first ("auto": the first that applies; CellModel)
KERNELS = ("auto", "compiled", "fused", "plain")


def compiled_step() -> tuple:
    """(:class:`cellwet.sim.kernel_compiled.CompiledStep`, None), or (None, the ImportError) where
    numba does not import (missing, or refusing this numpy)."""
    try:
        from cellwet.sim.kernel_compiled import CompiledStep
    except ImportError as exc:
        return None, exc
    return CompiledStep, None


@dataclass
class State:
    """Everything needed to continue a run (a checkpoint holds exactly this)."""

    phi: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    t_s: float = 0.0
    step: int = 0
    frame_offset_um: float = 0.0  # lab position of the grid's origin (rolls and frame motion)
    # the lab centre of mass at the last step (None before the first), from which the co-moving
    # frame's velocity is taken
    x_c_lab_um: float | None = None
    # the step within the face sweep's period (0 without a sweep)
    sweep_step: int = 0

    def copy(self) -> "State":
        return State(self.phi.copy(), self.ux.copy(), self.uy.copy(), self.t_s, self.step,
                     self.frame_offset_um, self.x_c_lab_um, self.sweep_step)


@dataclass
class StepInfo:
    stokes_iterations: int = 0
    stokes_residual: float = 0.0
    stokes_converged: bool = True
    area_um2: float = 0.0
    x_c_um: float = 0.0
    max_speed_um_per_s: float = 0.0
    extra: dict = field(default_factory=dict)


class CellModel:
    """Phase-field cell on one substrate or in a chamber (paper Eqs. S1, S2).

    ``kernel``: "compiled" computes the step with :class:`cellwet.sim.kernel_compiled.CompiledStep`
    (the fused step with its pointwise work in numba loops), "fused" with
    :class:`cellwet.sim.kernel.FusedStep`, both where they support the numerics (uniform rows,
    Richardson, float64, the scipy.fft backend), and "plain" the step as written term by term
    below; they agree to round-off (``tests/sim/test_kernel.py``). "auto" (default) takes the
    first of them that applies; ``self.kernel`` says which one runs. ``fft_workers``: scipy.fft
    threads of the fused steps.
    """

    def __init__(self, params: PhysicalParams, numerics: Numerics, fft=None, *,
                 kernel: str = "auto", fft_workers: int = 1):
        if kernel not in KERNELS:
            raise CellwetError(f"CellModel kernel = {kernel!r}: expected one of {', '.join(KERNELS)}")
        self.params = params
        self.numerics = numerics
        dtype = np.float32 if numerics.dtype == "float32" else np.float64
        self.grid = Grid(numerics.nx, numerics.ny, numerics.domain_x_um, numerics.domain_y_um,
                         dtype=dtype, fft=fft or ScipyFFT(), y_axis=row_map(params, numerics))
        check_resolution(params, numerics, self.grid)
        self.geometry = build_geometry(params, numerics, self.grid)
        self.drag = drag_coefficient(self.geometry.friction,
                                     damping_Pa_s_per_um=params.damping_Pa_s_per_um).astype(dtype)
        xi0 = float(self.drag.max())
        self.precond = stokes_preconditioner(self.grid, params, numerics, xi0=xi0)
        self.stepper = PhiStepper(self.grid, scheme=numerics.phase_field_scheme, dt_s=numerics.dt_s,
                                  relaxation_um_per_s=params.relaxation_um_per_s,
                                  interface_width_um=params.interface_width_um)
        self._solve = solve_cg if numerics.stokes_method == "cg" else solve_richardson
        self.sweep_steps = numerics.face_sweep_steps
        self.averaging_period_s = averaging_period(params, numerics)
        # the sweep's geometries: one column per field and step of the period (they depend on y
        # only), expanded to the grid for the step at hand
        self._columns: dict[int, tuple] = {0: _columns(self.geometry, self.drag)}
        self._current: tuple = (0, self.geometry, self.drag)
        if self.sweep_steps:
            # phi carried up by one sweep step, exp(-i k_y dy/N) (Nyquist row left unshifted)
            self._sweep_shift_hat = np.exp(-self.grid.iky * (self.grid.dy / self.sweep_steps))
        # the fused step calls scipy.fft itself: with another backend (NumpyFFT) the plain step
        scipy_backend = fft is None or type(fft) is ScipyFFT
        workers = fft_workers if fft is None else getattr(fft, "workers", 1)
        self._fused = None
        self.kernel = "plain"
        if kernel != "plain" and scipy_backend and fused_supported(numerics, self.grid):
            step, why = compiled_step() if kernel in ("auto", "compiled") else (None, None)
            if step is None and kernel == "compiled":
                raise CellwetError(f"CellModel kernel = 'compiled' needs numba, which does not import "
                                   f"here ({why}); pip install numba, or use kernel 'fused'")
            self._fused = (step or FusedStep)(self, workers=workers)
            self.kernel = "fused" if step is None else "compiled"

    # ------------------------------------------------------------------------------------------
    def initial_state(self) -> State:
        phi = initial_cell(self.params, self.geometry, chamber_start=self.numerics.chamber_start)
        zeros = np.zeros_like(phi)
        return State(phi, zeros, zeros.copy())

    # the face sweep --------------------------------------------------------------------------
    def face_offset_um(self, state: State) -> float:
        """How far the substrates stand above their place at ``state`` (the face sweep).

        With ``Numerics.face_sweep_period_s = T`` (N steps) the substrates and every field tied to
        them (chi, the adhesion well, the repulsion slab, the band, the friction) are translated
        upward by ``dy/N`` per step, and phi with them by the exact spectral translation
        ``phi_hat exp(-i k_y dy/N)``; after N steps both stand one row higher, which is the start
        rolled up by a row, and the fields are rolled back. The physics is translation invariant
        in y, so the sweep changes nothing in the continuum; on the grid it moves the faces
        through every placement between rows once per period, and a steady window of whole
        periods averages the placement error, the dominant error of uniform rows (one placement
        of standard is within +/-5% of the placement mean, docs/performance.md).
        """
        return state.sweep_step * self.grid.dy / self.sweep_steps if self.sweep_steps else 0.0

    def geometry_of(self, state: State):
        """The scene's geometry where the face sweep has carried it at ``state``."""
        return self._phase(state)[0]

    def _phase(self, state: State) -> tuple:
        """(geometry, drag) at the state's sweep step, on the full grid (contiguous arrays: a
        product with a broadcast column costs about twice as much, measured)."""
        j = state.sweep_step
        if j == self._current[0]:
            return self._current[1:]
        geo, drag = self.phase_columns(state)
        shape = self.grid.shape
        full = lambda col: np.ascontiguousarray(np.broadcast_to(col, shape))  # noqa: E731
        geo = replace(geo, grid=self.grid, **{k: full(getattr(geo, k)) for k in _Y_FIELDS})
        self._current = (j, geo, full(drag))
        return self._current[1:]

    def phase_columns(self, state: State) -> tuple:
        """(geometry, drag) at the state's sweep step with the fields that depend on y only
        (:data:`_Y_FIELDS`, the drag) as ``(ny, 1)`` columns (built once per sweep step)."""
        j = state.sweep_step
        if j not in self._columns:
            if not 0 <= j < max(self.sweep_steps, 1):
                raise CellwetError(f"state sweep_step = {j}: expected 0 <= step < "
                                   f"{max(self.sweep_steps, 1)} (the face sweep's steps per period)")
            # on two columns: the fields depend on y only (the same values as on the full
            # grid, tested), and the 500 geometries of standard's first sweep period cost a
            # tenth of a steady run when built on the whole grid
            geo = build_geometry(self.params, self.numerics, self._column_grid(),
                                 face_offset_um=self.face_offset_um(state))
            drag = drag_coefficient(geo.friction, damping_Pa_s_per_um=self.params.damping_Pa_s_per_um)
            self._columns[j] = _columns(geo, drag.astype(self.grid.dtype))
        return self._columns[j]

    def _column_grid(self) -> Grid:
        """The grid's rows on two columns (for the fields that depend on y only)."""
        g = self.grid
        if getattr(self, "_columns_grid", None) is None:
            self._columns_grid = Grid(2, g.ny, 2 * g.dx, g.ly_um, dtype=g.dtype, fft=g.fft,
                                      y_axis=g.y_axis)
        return self._columns_grid

    def _advance_sweep(self, state: State) -> None:
        """The next sweep step; at the end of a period the fields roll back down by one row."""
        if not self.sweep_steps:
            return
        state.sweep_step = (state.sweep_step + 1) % self.sweep_steps
        if state.sweep_step == 0:
            state.phi = np.roll(state.phi, -1, axis=0)
            state.ux = np.roll(state.ux, -1, axis=0)
            state.uy = np.roll(state.uy, -1, axis=0)

    # ------------------------------------------------------------------------------------------
    def forces(self, phi: np.ndarray, d, t_s: float, x_c: float, geometry=None
               ) -> tuple[np.ndarray, np.ndarray, float]:
        """F = (mu_ten + mu_adh + mu_area) grad(phi) + div(sigma^a); returns (Fx, Fy, area)."""
        p = self.params
        g = self.grid
        geometry = geometry if geometry is not None else self.geometry
        area = g.integrate(phi)
        mu = tension_potential(phi, d.laplacian, tension_pN=p.tension_pN,
                               interface_width_um=p.interface_width_um)
        mu += adhesion_potential(phi, geometry.adhesion_potential)
        mu += area_potential(area, target_area_um2=p.area_um2,
                             area_stiffness_pN_per_um=p.area_stiffness_pN_per_um)
        fx = mu * d.phi_x
        fy = mu * d.phi_y
        if p.active:
            amp = oscillation_amplitude(t_s, p.oscillation_period_s, p.oscillation_form)
            if amp != 0.0:
                rho = polarity_field(g, x_c, p.polarity, p.interface_width_um)
                sxx, sxy, syy = active_stress(phi, d.phi_x, d.phi_y, geometry.band, rho,
                                              protrusion_coefficient=p.protrusion_coefficient,
                                              interface_width_um=p.interface_width_um,
                                              amplitude=amp)
                ax, ay = g.tensor_divergence(sxx, sxy, syy)
                fx = fx + ax
                fy = fy + ay
        return fx, fy, area

    def operator(self, phi: np.ndarray, drag: np.ndarray | None = None) -> StokesOperator:
        return StokesOperator(self.grid, self.params.viscosity_pN_s_per_um * np.clip(phi, 0.0, None),
                              self.drag if drag is None else drag)

    def solve_velocity(self, state: State, d=None, *, tol: float | None = None, max_iter: int | None = None,
                       method: str | None = None):
        """The Stokes solve for the current phi (warm-started from the state's velocity), to the
        numerics' tolerance and iteration limit and by its method, or to ``tol`` / ``max_iter`` /
        by ``method`` ("richardson" or "cg") where given."""
        d = d if d is not None else phi_derivatives(self.grid, state.phi)
        x_c = observables.centre_of_mass_x(state.phi, self.grid)
        geo, drag = self._phase(state)
        fx, fy, area = self.forces(state.phi, d, state.t_s, x_c, geo)
        solve = self._solve if method is None else (solve_cg if method == "cg" else solve_richardson)
        res = solve(self.operator(state.phi, drag), fx, fy, state.ux, state.uy, self.precond,
                    tol=self.numerics.stokes_tol if tol is None else tol,
                    max_iter=self.numerics.stokes_max_iter if max_iter is None else max_iter)
        return res, d, area, x_c

    def step(self, state: State) -> tuple[State, StepInfo]:
        n = self.numerics
        p = self.params
        if self._fused is not None:
            res, x_c, area, phi, frame_u = self._fused.advance(state)
            x_lab = x_c + state.frame_offset_um
        else:
            res, d, area, x_c = self.solve_velocity(state)
            x_lab = x_c + state.frame_offset_um
            frame_u = self.frame_velocity(state, x_lab)
            rate = phi_rate(state.phi, d, res.ux - frame_u, res.uy,
                            relaxation_um_per_s=p.relaxation_um_per_s,
                            interface_width_um=p.interface_width_um, floor=n.grad_floor)
            phi = self.stepper.step(state.phi, rate,
                                    shift_hat=self._sweep_shift_hat if self.sweep_steps else None)
        new = State(phi, res.ux, res.uy, state.t_s + n.dt_s, state.step + 1,
                    state.frame_offset_um + frame_u * n.dt_s, x_lab, state.sweep_step)
        self._advance_sweep(new)
        self._recentre(new, x_c)
        umax = float(np.sqrt((res.ux ** 2 + res.uy ** 2).max()))
        info = StepInfo(res.iterations, res.residual, res.converged, area, x_lab, umax)
        return new, info

    def frame_velocity(self, state: State, x_lab_um: float) -> float:
        """Velocity U of the grid in the lab (``Numerics.frame``).

        "lab": U = 0; "constant": U = ``frame_velocity_um_per_s``; "comoving": U is the cell's
        centre-of-mass velocity over the last step. phi is advanced in the frame moving at U,
        ``dphi'/dt = -(u - U e_x).grad(phi') + relaxation`` with ``phi(x, t) = phi'(x - X(t), t)``,
        ``dX/dt = U``: the same physics (the substrates are uniform in x and u is the lab
        velocity), but a cell travelling steadily
        stands still on the grid, so a steady state of the scheme is an exact zero of the rate
        and its speed does not depend on dt (in the lab frame the semi-implicit filter acts on
        the travelling profile's ``-V phi_x`` and shifts the steady speed by a time-step error
        measured to fall only as about dt^(1/2); docs/performance.md).
        """
        n = self.numerics
        if n.frame == "constant":
            return n.frame_velocity_um_per_s
        if n.frame == "lab" or state.x_c_lab_um is None:
            return 0.0
        return (x_lab_um - state.x_c_lab_um) / n.dt_s

    def _recentre(self, state: State, x_c: float) -> None:
        """Roll the fields by whole cells so that the cell stays at the box centre."""
        g = self.grid
        shift = int(round((x_c - 0.5 * g.lx_um) / g.dx))
        if shift:
            state.phi = np.roll(state.phi, -shift, axis=1)
            state.ux = np.roll(state.ux, -shift, axis=1)
            state.uy = np.roll(state.uy, -shift, axis=1)
            state.frame_offset_um += shift * g.dx


def averaging_period(params: PhysicalParams, numerics: Numerics) -> float | None:
    """The period a steady window must hold whole multiples of: the oscillating protrusion's
    (Fig. S12), the face sweep's, or, with both, the longer when it holds whole multiples of the
    shorter (refused otherwise); None when neither is set."""
    periods = [t for t in (params.oscillation_period_s, numerics.face_sweep_period_steps_s or None) if t]
    if len(periods) < 2:
        return periods[0] if periods else None
    short, long_ = sorted(periods)
    ratio = long_ / short
    if abs(ratio - round(ratio)) > 1e-3 * ratio:
        osc = params.oscillation_period_s
        hint = "0"
        steps = osc / numerics.dt_s
        if abs(steps - round(steps)) < 1e-6 * steps:  # the longest sweep of whole steps that fits
            fits = [d for d in range(4, numerics.face_sweep_steps + 1) if round(steps) % d == 0]
            hint = f"{fits[-1] * numerics.dt_s:g} or 0" if fits else hint
        raise CellwetError(f"numerics face_sweep_period_s = {numerics.face_sweep_period_steps_s:g} s with "
                           f"oscillation_period_s = {osc:g} s: expected one to be a whole multiple of "
                           f"the other (a steady window holds whole periods of both); set "
                           f"face_sweep_period_s={hint}")
    return long_


_Y_FIELDS = ("chi", "chi_cells", "friction", "adhesion_potential", "band")


def _columns(geo, drag: np.ndarray) -> tuple:
    """(geometry, drag) with the fields that depend on y only kept as one column each."""
    return replace(geo, **{k: getattr(geo, k)[:, :1].copy() for k in _Y_FIELDS}), drag[:, :1].copy()


def stokes_preconditioner(grid: Grid, params: PhysicalParams, numerics: Numerics, *, xi0: float):
    """The Stokes iteration's preconditioner (``Numerics.stokes_preconditioner``); "rows" on mapped
    rows is exact in y, with ``phitilde`` at least :data:`MAPPED_ROWS_PHITILDE` (it has no grad-div
    term); on uniform rows both choices are the spectral one."""
    nu = params.viscosity_pN_s_per_um
    if numerics.stokes_preconditioner == "rows" and grid.metric is not None:
        return MappedRowsPreconditioner(
            grid, xi0=xi0, nu_phitilde=nu * max(numerics.precond_phitilde, MAPPED_ROWS_PHITILDE))
    return SpectralPreconditioner(grid, xi0=xi0, nu_phitilde=nu * numerics.precond_phitilde,
                                  grad_div=numerics.precond_grad_div)


def row_map(params: PhysicalParams, numerics: Numerics) -> FaceRefinedAxis | None:
    """Rows crowded where a substrate profile is sharper than the grid (None: uniform rows):
    ``numerics.face_refinement`` at each adhesive face (chi and the adhesion well, width delta)
    and ``numerics.repulsion_refinement`` at the face of its repulsion slab, eps inside the
    substrate (``chi(y + eps)``, the same width)."""
    r_a, r_r = numerics.face_refinement, numerics.repulsion_refinement
    if r_a == 1.0 and r_r == 1.0:
        return None
    eps = params.interface_width_um
    sharp, ratio = [], []
    for face, side in zip(face_positions(params, numerics), (+1, -1)):
        for y, r in ((face, r_a), (face - side * eps, r_r)):
            if r != 1.0:
                sharp.append(y)
                ratio.append(r)
    return FaceRefinedAxis(numerics.domain_y_um, numerics.ny, sharp, refinement=ratio,
                           width_um=numerics.face_refinement_width_um)


# the largest row-to-row change of width mapped rows may have: at 0.43 (face_refinement = 16 at
# 192 rows) the steady speed came out 6-38% above the reference, at 0.37 and below within 7%
# (docs/performance.md)
MAX_ROW_STRETCH = 0.4


def check_resolution(params: PhysicalParams, numerics: Numerics, grid: Grid) -> None:
    """Limits computable before a run: refuse settings the model cannot represent (on mapped
    rows: the widest row for resolution, the narrowest for stability, and the change of width
    from row to row, :data:`MAX_ROW_STRETCH`)."""
    eps = params.interface_width_um
    dy_max, dy_min = float(grid.row_width.max()), grid.min_row_width
    h = min(numerics.dx_um, dy_min)
    if eps < 2 * max(numerics.dx_um, dy_max):
        why = "" if grid.y_axis is None else (
            ", the widest rows left by face_refinement / repulsion_refinement; raise ny or lower them")
        raise CellwetError(
            f"parameter interface_width_um = {eps:g} um is narrower than two grid cells "
            f"({2 * max(numerics.dx_um, dy_max):.3g} um{why}); refine the grid or widen eps")
    if grid.y_axis is not None and grid.row_stretch > MAX_ROW_STRETCH:
        raise CellwetError(
            f"numerics face_refinement = {numerics.face_refinement:g}, repulsion_refinement = "
            f"{numerics.repulsion_refinement:g} with ny = {numerics.ny}: neighbouring rows differ in "
            f"width by up to {100 * grid.row_stretch:.0f}%, above the {100 * MAX_ROW_STRETCH:.0f}% "
            "mapped rows are measured to tolerate; raise ny or lower the refinement")
    if params.band_width_um < h and params.protrusion_mode == "band":
        raise CellwetError(f"parameter band_width_um = {params.band_width_um:g} um is narrower "
                           f"than a grid cell ({h:.3g} um)")
    if numerics.phase_field_scheme == "explicit":
        # forward Euler on phi_t = Gamma eps d_nn phi: stable for dt Gamma eps k_max^2 <= 2
        k2max = (np.pi / numerics.dx_um) ** 2 + (np.pi / dy_min) ** 2
        dt_max = 2.0 / (params.relaxation_um_per_s * eps * k2max)
        if numerics.dt_s > dt_max:
            raise CellwetError(
                f"numerics dt_s = {numerics.dt_s:g} s exceeds the explicit phase-field limit "
                f"2/(Gamma eps k_max^2) = {dt_max:.3g} s; reduce dt_s or use phase_field_scheme "
                "= semi_implicit")
    # the advective CFL limit depends on the flow and is checked during the run (BlowUpGuard)
    if params.area_um2 > 0.6 * numerics.domain_x_um * numerics.domain_y_um:
        raise CellwetError(f"parameter area_um2 = {params.area_um2:g} um^2 does not fit the "
                           f"{numerics.domain_x_um:g} x {numerics.domain_y_um:g} um domain")
