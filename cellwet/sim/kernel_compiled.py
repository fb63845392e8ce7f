"""The compiled step: the fused step (:mod:`cellwet.sim.kernel`) with its pointwise work in
numba loops (issue 20; docs/performance.md, "The step").

The fused step leaves about two thirds of a ``standard`` step to numpy's pointwise operations,
each a pass over the grid with its own call overhead (at 128 x 32, a chamber, the step was 3.3-3.9x
its transforms). Here each group of them is one compiled loop over the grid, and the fields that
depend on y only (the adhesion well, the protrusion band, the drag) are read from their columns
instead of from full arrays. The transforms, their batching and every formula are the fused
step's, in the same order of operations and without ``fastmath``, so the two agree to round-off
(``tests/sim/test_kernel.py``); the sums (the residual's Parseval norm) run in loop order, not
numpy's pairwise order, which moves them by round-off.

Per step (the fused step's cases, :func:`cellwet.sim.kernel.fused_supported`: uniform rows,
Richardson, float64):

* ``_derivative_spectra``: the five derivative spectra of phi;
* ``_force_terms``: ``mu = T (-eps lap phi + G'(phi)/eps) + 4 phi (phi-1)(phi-2) W + mu_area``
  times ``grad phi``, and the active stress ``sigma_a = -c A eps band phi rho (grad phi grad phi)``;
* ``_force_spectra``: ``F_hat = FFT(mu grad phi) + i k . FFT(sigma_a)``;
* per Stokes iteration ``_strain_spectra``, ``_stress_terms`` (``2 eta e``, ``xi u``),
  ``_residual`` (``r_hat``, its norm, ``P r_hat``) and ``_velocity_update``;
* ``_phi_rate_dt``: ``dt R = dt (-(u - U e_x).grad phi + Gamma (eps n.H.n - G'(phi)/eps))`` and,
  semi-implicit, ``_phi_update_spectrum``: ``S (phi_hat + filter FFT(dt R))`` (explicit: ``phi +
  dt R``, shifted by ``S`` with a sweep).

numba compiles each loop at its first call and caches the machine code beside this file
(``cache=True``), so only the first run after an install pays the compilation (about 7 s).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cellwet.sim.geometry import polarity_field
from cellwet.sim.kernel import FusedStep, _RowGrid
from cellwet.sim.observables import centre_of_mass_x
from cellwet.sim.stokes import StokesResult
from cellwet.sim.terms.active import oscillation_amplitude
from cellwet.sim.terms.area import area_potential

_JIT = {"cache": True, "nogil": True}


@njit(**_JIT)
def _derivative_spectra(h, ikx, iky, mkx2, ikxy, mky2, out):
    ny, nk = h.shape
    for j in range(ny):
        for i in range(nk):
            v = h[j, i]
            out[0, j, i] = ikx[j, i] * v
            out[1, j, i] = iky[j, i] * v
            out[2, j, i] = mkx2[j, i] * v
            out[3, j, i] = ikxy[j, i] * v
            out[4, j, i] = mky2[j, i] * v


@njit(**_JIT)
def _force_terms(phi, px, py, pxx, pyy, well, band, rho, tension, eps, mu_area, pre_coef, active, out):
    ny, nx = phi.shape
    for j in range(ny):
        w = well[j]
        b = band[j]
        for i in range(nx):
            a = phi[j, i]
            gp = 36.0 * a * (1.0 - a) * (1.0 - 2.0 * a)
            mu = tension * (-eps * (pxx[j, i] + pyy[j, i]) + gp / eps)
            mu += 4.0 * a * (a - 1.0) * (a - 2.0) * w
            mu += mu_area
            x = px[j, i]
            y = py[j, i]
            out[0, j, i] = mu * x
            out[1, j, i] = mu * y
            if active:
                pre = pre_coef * b * a * rho[i]
                q = pre * x
                out[2, j, i] = q * x
                out[3, j, i] = q * y
                out[4, j, i] = pre * y * y


@njit(**_JIT)
def _force_spectra(s, ikx, iky, fx, fy):
    ny, nk = fx.shape
    for j in range(ny):
        for i in range(nk):
            fx[j, i] = s[0, j, i] + ikx[j, i] * s[2, j, i] + iky[j, i] * s[3, j, i]
            fy[j, i] = s[1, j, i] + ikx[j, i] * s[3, j, i] + iky[j, i] * s[4, j, i]


@njit(**_JIT)
def _parseval_term(w, a, b):
    """One coefficient's share of |(a, b)|^2 on the half spectrum (weight w)."""
    return w * (a.real ** 2 + a.imag ** 2 + b.real ** 2 + b.imag ** 2)


@njit(**_JIT)
def _parseval_norm(ax, ay, w):
    ny, nk = ax.shape
    s = 0.0
    for j in range(ny):
        for i in range(nk):
            s += _parseval_term(w[j, i], ax[j, i], ay[j, i])
    return np.sqrt(s)


@njit(**_JIT)
def _strain_spectra(u_hat, ikx, iky, out):
    ny, nk = ikx.shape
    for j in range(ny):
        for i in range(nk):
            ux = u_hat[0, j, i]
            uy = u_hat[1, j, i]
            out[0, j, i] = ikx[j, i] * ux
            out[1, j, i] = iky[j, i] * uy
            out[2, j, i] = iky[j, i] * ux + ikx[j, i] * uy


@njit(**_JIT)
def _stress_terms(gr, ux, uy, phi, nu, drag, out):
    ny, nx = phi.shape
    for j in range(ny):
        xi = drag[j]
        for i in range(nx):
            eta = nu * max(phi[j, i], 0.0)
            two_eta = 2.0 * eta
            out[0, j, i] = two_eta * gr[0, j, i]
            out[1, j, i] = eta * gr[2, j, i]
            out[2, j, i] = two_eta * gr[1, j, i]
            out[3, j, i] = xi * ux[j, i]
            out[4, j, i] = xi * uy[j, i]


@njit(**_JIT)
def _residual(fx, fy, t, ikx, iky, pxx, pxy, pyy, w, du_hat):
    """r_hat = F_hat - FFT(xi u) + i k . FFT(2 eta e); returns |r| (Parseval) and fills P r_hat."""
    ny, nk = fx.shape
    s = 0.0
    for j in range(ny):
        for i in range(nk):
            kx = ikx[j, i]
            ky = iky[j, i]
            rx = fx[j, i] - t[3, j, i] + kx * t[0, j, i] + ky * t[1, j, i]
            ry = fy[j, i] - t[4, j, i] + kx * t[1, j, i] + ky * t[2, j, i]
            s += _parseval_term(w[j, i], rx, ry)
            du_hat[0, j, i] = pxx[j, i] * rx + pxy[j, i] * ry
            du_hat[1, j, i] = pxy[j, i] * rx + pyy[j, i] * ry
    return np.sqrt(s)


@njit(**_JIT)
def _velocity_update(ux, uy, du, new_ux, new_uy):
    """u + du into the new arrays; returns (max |du|, max |u + du|) over both components, NaN
    for both where any value is NaN: the iteration then runs to its limit and reports itself not
    converged (the fused step's Python ``max`` can miss a NaN in one component), and the run's
    guard stops a run whose flow is not finite."""
    ny, nx = ux.shape
    change = 0.0
    scale = 0.0
    nan = False
    for j in range(ny):
        for i in range(nx):
            a = du[0, j, i]
            b = du[1, j, i]
            x = ux[j, i] + a
            y = uy[j, i] + b
            new_ux[j, i] = x
            new_uy[j, i] = y
            nan = nan or x != x or y != y or a != a or b != b
            change = max(change, abs(a), abs(b))
            scale = max(scale, abs(x), abs(y))
    if nan:
        return np.nan, np.nan
    return change, scale


@njit(**_JIT)
def _hermitian_add(du_hat, u_hat, neg_ky):
    """Project du_hat's columns k_x = 0 and Nyquist on real fields' spectra, then u_hat += du_hat."""
    m, ny, nk = du_hat.shape
    col = np.empty(ny, dtype=du_hat.dtype)
    for c in range(m):
        for i in (0, nk - 1):
            for j in range(ny):
                col[j] = du_hat[c, j, i]
            for j in range(ny):
                du_hat[c, j, i] = 0.5 * (col[j] + np.conj(col[neg_ky[j]]))
    for c in range(m):
        for j in range(ny):
            for i in range(nk):
                u_hat[c, j, i] += du_hat[c, j, i]


@njit(**_JIT)
def _phi_rate_dt(phi, px, py, pxx, pxy, pyy, ux, uy, frame_u, relax, eps, floor, dt, out):
    ny, nx = phi.shape
    for j in range(ny):
        for i in range(nx):
            x = px[j, i]
            y = py[j, i]
            a = phi[j, i]
            g2 = x ** 2 + y ** 2
            num = x ** 2 * pxx[j, i] + 2.0 * x * y * pxy[j, i] + y ** 2 * pyy[j, i]
            gp = 36.0 * a * (1.0 - a) * (1.0 - 2.0 * a)
            rel = eps * (num / (g2 + floor)) - gp / eps
            rate = -((ux[j, i] - frame_u) * x + uy[j, i] * y) + relax * rel
            out[j, i] = dt * rate


@njit(**_JIT)
def _phi_update_spectrum(h, filt, q_hat, shift, out):
    """out = S (h + filter q_hat), S a column (all ones without a sweep)."""
    ny, nk = h.shape
    for j in range(ny):
        s = shift[j]
        for i in range(nk):
            out[j, i] = s * (h[j, i] + filt[j, i] * q_hat[j, i])


class CompiledStep(FusedStep):
    """The fused step with compiled pointwise loops (same arguments as :class:`FusedStep`)."""

    def __init__(self, model, *, workers: int = 1):
        super().__init__(model, workers=workers)
        g = model.grid
        ny, nkx = g.ny, g.nx // 2 + 1
        st = model.stepper
        self.filter = np.ascontiguousarray(np.broadcast_to(st.filter, (ny, nkx)))
        if model.sweep_steps:
            self.shift = np.ascontiguousarray(np.broadcast_to(model._sweep_shift_hat, (ny, 1))[:, 0])
        else:
            self.shift = np.ones(ny, complex)
        self._fx = np.empty((ny, nkx), complex)
        self._fy = np.empty((ny, nkx), complex)
        self._du_hat = np.empty((2, ny, nkx), complex)
        self._rate = np.empty(g.shape)
        self._new_hat = np.empty((ny, nkx), complex)
        self._rho = np.zeros(g.nx)

    def derivatives(self, phi):
        h = self._r2c(phi)
        s = self._spec5
        _derivative_spectra(h, self.ikx, self.iky, self.mkx2, self.ikxy, self.mky2, s)
        d = self._c2r(s)
        return h, d[0], d[1], d[2], d[3], d[4]

    def advance(self, state):
        m = self.model
        g, n, p = m.grid, m.numerics, m.params
        eps = p.interface_width_um
        phi = state.phi
        h, phi_x, phi_y, phi_xx, phi_xy, phi_yy = self.derivatives(phi)
        x_c = centre_of_mass_x(phi, g)
        geo, drag = m.phase_columns(state)
        # forces
        area = g.integrate(phi)
        mu_area = area_potential(area, target_area_um2=p.area_um2,
                                 area_stiffness_pN_per_um=p.area_stiffness_pN_per_um)
        amp = oscillation_amplitude(state.t_s, p.oscillation_period_s, p.oscillation_form) if p.active else 0.0
        active = amp != 0.0
        if active:
            self._rho = polarity_field(_RowGrid(self.x_row, g.lx_um), x_c, p.polarity, eps)[0]
        r = self._real5
        _force_terms(phi, phi_x, phi_y, phi_xx, phi_yy, geo.adhesion_potential[:, 0], geo.band[:, 0],
                     self._rho, p.tension_pN, eps, mu_area, -(p.protrusion_coefficient * amp * eps),
                     active, r)
        if active:
            _force_spectra(self._r2c(r), self.ikx, self.iky, self._fx, self._fy)
            fx_hat, fy_hat = self._fx, self._fy
        else:
            s = self._r2c(r[:2])
            fx_hat, fy_hat = s[0], s[1]
        res = self._solve(fx_hat, fy_hat, state.ux, state.uy, phi, drag[:, 0], tol=n.stokes_tol,
                          max_iter=n.stokes_max_iter)
        frame_u = m.frame_velocity(state, x_c + state.frame_offset_um)
        st = m.stepper
        _phi_rate_dt(phi, phi_x, phi_y, phi_xx, phi_xy, phi_yy, res.ux, res.uy, frame_u,
                     p.relaxation_um_per_s, eps, n.grad_floor, st.dt, self._rate)
        if st.scheme == "semi_implicit":
            _phi_update_spectrum(h, self.filter, self._r2c(self._rate), self.shift, self._new_hat)
            new = self._c2r(self._new_hat)
        else:  # explicit: phi + dt R, translated by the sweep's shift where there is one
            new = phi + self._rate
            if m.sweep_steps:
                new = self._c2r(m._sweep_shift_hat * self._r2c(new))
        return res, x_c, area, new, frame_u

    def _solve(self, fx_hat, fy_hat, ux0, uy0, phi, drag_col, *, tol, max_iter):
        """The fused step's Richardson iteration (:meth:`FusedStep.solve`), its loops compiled."""
        m = self.model
        nu = m.params.viscosity_pN_s_per_um
        fn = _parseval_norm(fx_hat, fy_hat, self.parseval)
        u_hat = self._r2c(np.stack((ux0, uy0)))
        ux, uy = ux0, uy0
        s3, r5, du_hat = self._spec3, self._real5, self._du_hat
        converged = False
        res = 0.0
        it = 0
        for it in range(1, max_iter + 1):
            _strain_spectra(u_hat, self.ikx, self.iky, s3)
            gr = self._c2r(s3)  # d_x u_x, d_y u_y, d_y u_x + d_x u_y
            _stress_terms(gr, ux, uy, phi, nu, drag_col, r5)
            t = self._r2c(r5)
            rn = _residual(fx_hat, fy_hat, t, self.ikx, self.iky, self.pxx, self.pxy, self.pyy,
                           self.parseval, du_hat)
            res = rn / fn if fn > 0 else rn
            du = self._c2r(du_hat)
            new_ux, new_uy = np.empty_like(ux0), np.empty_like(uy0)
            change, scale = _velocity_update(ux, uy, du, new_ux, new_uy)
            ux, uy = new_ux, new_uy
            _hermitian_add(du_hat, u_hat, self.neg_ky)
            if scale == 0.0 or change / scale < tol:
                converged = True
                break
        return StokesResult(ux, uy, it, res, converged)

