"""The fused time step: the same step as :meth:`cellwet.sim.model.CellModel.step` with fewer
transforms, batched, in preallocated buffers (issue 20; docs/performance.md, "The step").

What it changes against the plain step (which stays, ``CellModel(..., kernel="plain")``), all of it
exact in arithmetic and equal to round-off (``tests/sim/test_kernel.py``: 1e-10 relative over
hundreds of steps):

* **Spectra reused.** phi's transform, taken once for its derivatives, is the one the
  semi-implicit update filters (the plain step transforms phi again). The force's spectrum
  ``F_hat = FFT(mu grad phi) + i k . FFT(sigma_a)`` is formed once per step; the Stokes residual
  ``r_hat = F_hat - FFT(xi u) + i k . FFT(T(u))`` is built in Fourier space, where the
  preconditioner acts, so the divergences are never brought back to real space.
* **The velocity's spectrum carried** through the iteration (``u_hat += P r_hat``, projected on
  the spectra of real fields), so ``u`` is transformed once per step, not once per iteration.
* **One symmetric gradient**: ``d_y u_x + d_x u_y`` from one spectrum (one inverse transform, not
  two).
* **Batched transforms**: every group of independent transforms is one ``scipy.fft`` call on a
  stacked array, which removes most of the per-call overhead at 128 x 64.
* **Norms by Parseval** on the real-to-complex half spectrum (the columns k_x = 0 and Nyquist
  weighted once, the others twice).

Transforms per step: 15 + 10 per Stokes iteration (the plain step: 14 + 15; a standard step
makes about 1.07 iterations). It supports uniform
rows, the Richardson iteration and float64 (the presets draft, standard, accurate, paper);
anything else takes the plain step (:func:`fused_supported`).
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from cellwet.sim.geometry import double_well_derivative, polarity_field
from cellwet.sim.observables import centre_of_mass_x
from cellwet.sim.phasefield import PhiDerivatives, phi_rate
from cellwet.sim.stokes import StokesResult
from cellwet.sim.terms.active import oscillation_amplitude
from cellwet.sim.terms.area import area_potential


def _pocketfft():
    """scipy.fft's own transform routines without its Python wrapper (argument checks, the
    backend's dispatch: about 0.1 of the 0.5-0.6 ms of a 128 x 32 step's transforms, measured),
    where this scipy has them and they return exactly ``scipy.fft.rfft2`` / ``irfft2``'s values;
    else None. :func:`r2c` and :func:`c2r` call them for one worker and matching shapes, the
    public functions otherwise (which check ``workers`` and pad or cut to ``shape``)."""
    try:
        from scipy.fft._pocketfft import pypocketfft as pf

        a = np.sin(np.arange(96.0)).reshape(2, 8, 6)
        h = scipy.fft.rfft2(a, axes=(-2, -1))
        ok = (np.array_equal(pf.r2c(a, (1, 2), True, 0, None, 1), h)
              and np.array_equal(pf.c2r(h, (1, 2), 6, False, 2, None, 1),
                                 scipy.fft.irfft2(h, s=(8, 6), axes=(-2, -1))))
    except Exception:  # noqa: BLE001 -- any change of the private module: use the public one
        return None
    return pf if ok else None


_PFFT = _pocketfft()


def r2c(a: np.ndarray, *, workers: int = 1) -> np.ndarray:
    """``scipy.fft.rfft2`` over the last two axes (batched over the leading ones)."""
    if _PFFT is not None and workers == 1:
        return _PFFT.r2c(a, (a.ndim - 2, a.ndim - 1), True, 0, None, workers)
    return scipy.fft.rfft2(a, axes=(-2, -1), workers=workers)


def c2r(a_hat: np.ndarray, shape: tuple, *, workers: int = 1) -> np.ndarray:
    """``scipy.fft.irfft2(a_hat, s=shape)`` over the last two axes (batched over the leading ones)."""
    if _PFFT is not None and workers == 1 and a_hat.shape[-2] == shape[0]:
        return _PFFT.c2r(a_hat, (a_hat.ndim - 2, a_hat.ndim - 1), shape[1], False, 2, None, workers)
    return scipy.fft.irfft2(a_hat, s=shape, axes=(-2, -1), workers=workers)


def fused_supported(numerics, grid) -> bool:
    """Whether the fused step computes this model's step: uniform rows, Richardson, float64."""
    return (grid.metric is None and numerics.stokes_method == "richardson"
            and numerics.dtype == "float64" and grid.nx % 2 == 0 and grid.ny % 2 == 0)


class FusedStep:
    """The fused step of one model (holds its buffers; not thread-safe).

    Parameters
    ----------
    model : CellModel
        The model whose step this computes (its grid, parameters, numerics, preconditioner,
        stepper and sweep).
    workers : int
        ``scipy.fft`` worker threads (1: measured not to pay at 128 x 64 on 2 cores).
    """

    def __init__(self, model, *, workers: int = 1):
        g = model.grid
        self.model = model
        self.workers = workers
        self.shape = g.shape
        ny, nkx = g.ny, g.nx // 2 + 1
        self.ikx = np.broadcast_to(g.ikx, (ny, nkx)).copy()
        self.iky = np.broadcast_to(g.iky, (ny, nkx)).copy()
        self.ikxy = self.ikx * self.iky
        self.mkx2 = np.broadcast_to(-g.kx2, (ny, nkx)).copy()
        self.mky2 = np.broadcast_to(-g.ky2, (ny, nkx)).copy()
        # Parseval on the half spectrum: sum_x a^2 = (1/N) sum_k w_k |a_hat_k|^2
        w = np.full((ny, nkx), 2.0)
        w[:, 0] = 1.0
        w[:, -1] = 1.0
        self.parseval = w / (g.nx * g.ny)
        self.neg_ky = (-np.arange(ny)) % ny
        pre = model.precond
        d = pre.l - pre.t
        # the preconditioner's blocks as full arrays: P = [[t + d lxx, d lxy], [d lxy, t + d lyy]]
        self.pxx = np.broadcast_to(pre.t + d * pre.lxx, (ny, nkx)).copy()
        self.pxy = np.broadcast_to(d * pre.lxy, (ny, nkx)).copy()
        self.pyy = np.broadcast_to(pre.t + d * pre.lyy, (ny, nkx)).copy()
        self.x_row = g.X[:1, :]
        # buffers
        self._spec5 = np.empty((5, ny, nkx), complex)
        self._real5 = np.empty((5, ny, g.nx))
        self._spec3 = np.empty((3, ny, nkx), complex)

    # transforms ---------------------------------------------------------------------------------
    def _r2c(self, a: np.ndarray) -> np.ndarray:
        return r2c(a, workers=self.workers)

    def _c2r(self, a_hat: np.ndarray) -> np.ndarray:
        return c2r(a_hat, self.shape, workers=self.workers)

    def _norm(self, ax_hat: np.ndarray, ay_hat: np.ndarray) -> float:
        w = self.parseval
        s = (w * (ax_hat.real ** 2 + ax_hat.imag ** 2 + ay_hat.real ** 2 + ay_hat.imag ** 2)).sum()
        return float(np.sqrt(s))

    def _hermitian(self, a_hat: np.ndarray) -> None:
        """Project the columns k_x = 0 and Nyquist on the spectra of real fields, in place
        (what ``rfft2(irfft2(a_hat))`` does)."""
        for col in (0, -1):
            c = a_hat[..., :, col]
            c[...] = 0.5 * (c + np.conj(c[..., self.neg_ky]))

    # the step -----------------------------------------------------------------------------------
    def advance(self, state):
        """(Stokes result, x_c, area, phi^{n+1}, frame velocity) of one step from ``state``: the
        plain step's arithmetic with spectra reused."""
        m = self.model
        n, p = m.numerics, m.params
        phi = state.phi
        h, phi_x, phi_y, phi_xx, phi_xy, phi_yy = self.derivatives(phi)
        x_c = centre_of_mass_x(phi, m.grid)
        geo, drag = m._phase(state)
        fx_hat, fy_hat, area = self.force_hat(state, phi, phi_x, phi_y, phi_xx, phi_yy, geo, x_c)
        res = self.solve(fx_hat, fy_hat, state.ux, state.uy,
                         p.viscosity_pN_s_per_um * np.clip(phi, 0.0, None), drag,
                         tol=n.stokes_tol, max_iter=n.stokes_max_iter)
        frame_u = m.frame_velocity(state, x_c + state.frame_offset_um)
        d = PhiDerivatives(phi_x, phi_y, phi_xx, phi_xy, phi_yy)
        rate = phi_rate(phi, d, res.ux - frame_u, res.uy, relaxation_um_per_s=p.relaxation_um_per_s,
                        interface_width_um=p.interface_width_um, floor=n.grad_floor)
        st = m.stepper
        shift = m._sweep_shift_hat if m.sweep_steps else None
        if st.scheme == "semi_implicit":  # phi's spectrum reused: one transform fewer
            new_hat = h + st.filter * self._r2c(st.dt * rate)
            new = self._c2r(new_hat if shift is None else shift * new_hat)
        else:
            new = st.step(phi, rate, shift_hat=shift)
        return res, x_c, area, new, frame_u

    def derivatives(self, phi: np.ndarray):
        """(phi_hat, phi_x, phi_y, phi_xx, phi_xy, phi_yy): one forward, one batched inverse."""
        h = self._r2c(phi)
        s = self._spec5
        np.multiply(self.ikx, h, out=s[0])
        np.multiply(self.iky, h, out=s[1])
        np.multiply(self.mkx2, h, out=s[2])
        np.multiply(self.ikxy, h, out=s[3])
        np.multiply(self.mky2, h, out=s[4])
        d = self._c2r(s)
        return h, d[0], d[1], d[2], d[3], d[4]

    def force_hat(self, state, phi, phi_x, phi_y, phi_xx, phi_yy, geo, x_c):
        """(Fx_hat, Fy_hat, area): the spectrum of ``(mu_ten + mu_adh + mu_area) grad phi +
        div sigma_a`` (the plain step's :meth:`CellModel.forces`)."""
        m = self.model
        p = m.params
        g = m.grid
        eps = p.interface_width_um
        area = g.integrate(phi)
        gp = double_well_derivative(phi)
        # tension + adhesion + area (the same sums as terms/tension, adhesion, area)
        mu = p.tension_pN * (-eps * (phi_xx + phi_yy) + gp / eps)
        mu += 4.0 * phi * (phi - 1.0) * (phi - 2.0) * geo.adhesion_potential
        mu += area_potential(area, target_area_um2=p.area_um2,
                             area_stiffness_pN_per_um=p.area_stiffness_pN_per_um)
        r = self._real5
        np.multiply(mu, phi_x, out=r[0])
        np.multiply(mu, phi_y, out=r[1])
        n = 2
        amp = oscillation_amplitude(state.t_s, p.oscillation_period_s, p.oscillation_form) if p.active else 0.0
        if amp != 0.0:
            rho = polarity_field(_RowGrid(self.x_row, g.lx_um), x_c, p.polarity, eps)
            pre = -(p.protrusion_coefficient * amp * eps) * geo.band * phi * rho
            np.multiply(pre * phi_x, phi_x, out=r[2])
            np.multiply(pre * phi_x, phi_y, out=r[3])
            np.multiply(pre * phi_y, phi_y, out=r[4])
            n = 5
        s = self._r2c(r[:n])
        fx, fy = s[0], s[1]
        if n == 5:
            fx = fx + self.ikx * s[2] + self.iky * s[3]
            fy = fy + self.ikx * s[3] + self.iky * s[4]
        return fx, fy, area

    def solve(self, fx_hat, fy_hat, ux0, uy0, viscosity, drag, *, tol, max_iter):
        """The Richardson iteration ``L0 u_{k+1} = (L0 - L) u_k + F`` in Fourier space, stopped
        by ``max|u_{k+1} - u_k| / max|u_k| < tol`` (:func:`cellwet.sim.stokes.solve_richardson`)."""
        fn = self._norm(fx_hat, fy_hat)
        u_hat = self._r2c(np.stack((ux0, uy0)))
        ux, uy = ux0, uy0
        ikx, iky = self.ikx, self.iky
        s3, r5 = self._spec3, self._real5
        converged = False
        res = 0.0
        it = 0
        two_eta = 2.0 * viscosity
        for it in range(1, max_iter + 1):
            uxh, uyh = u_hat[0], u_hat[1]
            np.multiply(ikx, uxh, out=s3[0])
            np.multiply(iky, uyh, out=s3[1])
            np.multiply(iky, uxh, out=s3[2])
            s3[2] += ikx * uyh
            gr = self._c2r(s3)  # d_x u_x, d_y u_y, d_y u_x + d_x u_y
            np.multiply(two_eta, gr[0], out=r5[0])
            np.multiply(viscosity, gr[2], out=r5[1])
            np.multiply(two_eta, gr[1], out=r5[2])
            np.multiply(drag, ux, out=r5[3])
            np.multiply(drag, uy, out=r5[4])
            t = self._r2c(r5)
            rx = fx_hat - t[3] + ikx * t[0] + iky * t[1]
            ry = fy_hat - t[4] + ikx * t[1] + iky * t[2]
            rn = self._norm(rx, ry)
            res = rn / fn if fn > 0 else rn
            du_hat = np.stack((self.pxx * rx + self.pxy * ry, self.pxy * rx + self.pyy * ry))
            du = self._c2r(du_hat)
            ux = ux + du[0]
            uy = uy + du[1]
            self._hermitian(du_hat)
            u_hat += du_hat
            change = max(np.abs(du[0]).max(), np.abs(du[1]).max())
            scale = max(np.abs(ux).max(), np.abs(uy).max())
            if scale == 0.0 or change / scale < tol:
                converged = True
                break
        return StokesResult(ux, uy, it, res, converged)


class _RowGrid:
    """The x coordinates of one row, for :func:`polarity_field` (the polarity depends on x only;
    the same values as on the full grid, broadcast over the rows)."""

    def __init__(self, x_row: np.ndarray, lx_um: float):
        self.X = x_row
        self.lx_um = lx_um
