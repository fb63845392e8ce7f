"""Periodic grid, wavenumbers and spectral operators.

Arrays are indexed ``[iy, ix]`` (shape ``(ny, nx)``): y is the vertical (substrate-normal) axis.
Transforms go through one backend object: :class:`NumpyFFT` (a drop-in over :mod:`numpy.fft`, the
reference) or :class:`ScipyFFT` (the default: the same transforms to 1e-12 in a test, about 1.1x
faster per step at the standard grid, and it keeps float32 as float32 where numpy.fft computes in
float64; docs/performance.md).

First derivatives zero the Nyquist mode (the derivative of a real field must be real); the
Laplacian keeps it. With that choice the discrete first derivative is skew-symmetric and the
discrete Stokes operator is symmetric positive definite, which the CG solver relies on.

Rows refined at the substrate faces (:class:`FaceRefinedAxis`): y is a smooth periodic map
``y = Y(s)`` of a uniform coordinate s, so the transforms stay FFTs in (x, s) and

``d/dy = m d/ds``, ``d2/dy2 = m^2 d2/ds2 + m m_s d/ds``, ``int f dy = int f Y'(s) ds``,
``m = 1/Y'(s)``, ``m_s = dm/ds``.

A divergence is taken in conservation form, ``div F = m [d/dx (Y' F_x) + d/ds F_y]`` (one inverse
transform per component, as on the uniform grid). With the weights ``Y'`` the discrete d/dy is
skew-adjoint, so the Stokes operator stays self-adjoint in the weighted inner product.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class NumpyFFT:
    """Real 2D FFT backend over :mod:`numpy.fft` (the reference backend)."""

    name = "numpy"

    def rfft2(self, a: np.ndarray) -> np.ndarray:
        return np.fft.rfft2(a)

    def irfft2(self, a_hat: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        return np.fft.irfft2(a_hat, s=shape)


class ScipyFFT:
    """Real 2D FFT backend over :mod:`scipy.fft` (same results, optional worker threads)."""

    name = "scipy"

    def __init__(self, workers: int = 1):
        import scipy.fft

        self._fft = scipy.fft
        self.workers = workers

    def rfft2(self, a: np.ndarray) -> np.ndarray:
        return self._fft.rfft2(a, workers=self.workers)

    def irfft2(self, a_hat: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        return self._fft.irfft2(a_hat, s=shape, workers=self.workers)


class FaceRefinedAxis:
    """A periodic axis whose rows crowd at given faces: row density ``rho(y)`` relative to far away

    ``rho(y) = 1 + sum_f (r_f - 1) exp(-wrap(y - y_f)^2 / (2 w^2))``

    (r_f the refinement at face f, one number for all or one per face; w the half-width),
    ``s(y) = C int_0^y rho``, ``C = L / int_0^L rho``, so that ``Y(s)`` maps [0, L) onto itself;
    ``m = 1/Y' = C rho(Y)``, ``m_s = rho'(Y)/rho(Y)``. Row positions are found by Newton's method
    on the closed form of ``int rho`` (erf), exact to rounding. The map itself must be resolved
    by the rows: the bump spans ``w C r_f / ds`` rows in s (about 5 at the settings measured); the
    spectral accuracy of d/dy on it is tested (``tests/sim/test_face_refined_rows.py``).
    """

    def __init__(self, length_um: float, n: int, faces_um, *, refinement: float, width_um: float):
        from scipy.special import erf

        self._erf = erf
        self.length = float(length_um)
        self.n = int(n)
        self.faces = np.asarray([float(f) % self.length for f in faces_um])
        self.beta = np.broadcast_to(np.asarray(refinement, dtype=float) - 1.0, self.faces.shape)
        self.beta = np.repeat(self.beta, 3)  # one per periodic image (see _centres)
        self.w = float(width_um)
        self.C = self.length / self._integral(np.array([self.length]))[0]
        self.ds = self.length / self.n
        s = np.arange(self.n) * self.ds
        self.y = self.y_of_s(s)
        rho = self.density(self.y)
        self.metric = self.C * rho  # m = ds/dy
        self.metric_s = self.density_derivative(self.y) / rho  # dm/ds
        self.row_width = self.ds / self.metric  # Y'(s) ds, um

    def _centres(self):
        return (self.faces[:, None] + self.length * np.array([-1.0, 0.0, 1.0])[None, :]).ravel()

    def density(self, y: np.ndarray) -> np.ndarray:
        d = np.asarray(y, dtype=float)[..., None] - self._centres()
        return 1.0 + (self.beta * np.exp(-0.5 * (d / self.w) ** 2)).sum(axis=-1)

    def density_derivative(self, y: np.ndarray) -> np.ndarray:
        d = np.asarray(y, dtype=float)[..., None] - self._centres()
        return (-self.beta * d / self.w ** 2 * np.exp(-0.5 * (d / self.w) ** 2)).sum(axis=-1)

    def _integral(self, y: np.ndarray) -> np.ndarray:
        """int_0^y rho."""
        c = self._centres()
        a = np.sqrt(2.0) * self.w
        y = np.asarray(y, dtype=float)
        g = (self.beta * (self._erf((y[..., None] - c) / a) - self._erf(-c / a))).sum(axis=-1)
        return y + self.w * np.sqrt(0.5 * np.pi) * g

    def s_of_y(self, y: np.ndarray) -> np.ndarray:
        return self.C * self._integral(y)

    def y_of_s(self, s: np.ndarray) -> np.ndarray:
        """Y(s): linear interpolation in a fine table of s(y), then Newton's method (s(y) is
        increasing; from that start Newton converges in a few steps). Periodic in s."""
        s = np.asarray(s, dtype=float)
        wraps = np.floor(s / self.length)
        s0 = s - wraps * self.length
        if not hasattr(self, "_table"):
            yf = np.linspace(0.0, self.length, 64 * self.n + 1)
            self._table = (self.s_of_y(yf), yf)
        y = np.interp(s0, *self._table)
        for _ in range(20):
            step = (self.s_of_y(y) - s0) / (self.C * self.density(y))
            y = y - step
            if np.abs(step).max() < 1e-12 * self.length:
                break
        return y + wraps * self.length


@dataclass
class Grid:
    """A periodic ``nx x ny`` grid over ``lx_um x ly_um`` with spectral operators."""

    nx: int
    ny: int
    lx_um: float
    ly_um: float
    dtype: type = np.float64
    fft: object = field(default_factory=ScipyFFT)
    y_axis: FaceRefinedAxis | None = None  # None: uniform rows

    def __post_init__(self) -> None:
        self.dx = self.lx_um / self.nx
        self.dy = self.ly_um / self.ny  # the mean row width (the s spacing when rows are mapped)
        self.shape = (self.ny, self.nx)
        self.x = (np.arange(self.nx) * self.dx).astype(self.dtype)
        ax = self.y_axis
        if ax is not None and (ax.n != self.ny or abs(ax.length - self.ly_um) > 1e-9):
            raise ValueError("y_axis does not match the grid's ny and ly_um")
        y = np.arange(self.ny) * self.dy if ax is None else ax.y
        self.y = y.astype(self.dtype)
        self.X, self.Y = np.meshgrid(self.x, self.y)
        # row widths (um) and, for mapped rows, m = ds/dy, dm/ds and the Jacobian dy/ds (columns)
        self.row_width = np.full(self.ny, self.dy) if ax is None else ax.row_width.copy()
        if ax is None:
            self.metric = self.metric_s = self.jacobian = None
            self.metric_max = 1.0
        else:
            self.metric = ax.metric[:, None].astype(self.dtype)
            self.metric_s = ax.metric_s[:, None].astype(self.dtype)
            self.jacobian = (1.0 / ax.metric)[:, None].astype(self.dtype)
            self.metric_max = float(ax.metric.max())
        self._weights = self.row_width[:, None] * self.dx
        kx = 2 * np.pi * np.fft.rfftfreq(self.nx, d=self.dx)
        ky = 2 * np.pi * np.fft.fftfreq(self.ny, d=self.dy)
        self.kx2 = kx[None, :] ** 2
        self.ky2 = ky[:, None] ** 2
        self.k2 = self.kx2 + self.ky2
        kx_d = kx.copy()
        ky_d = ky.copy()
        kx_d[-1] = 0.0  # Nyquist of the rfft axis (nx even)
        ky_d[self.ny // 2] = 0.0
        self.ikx = (1j * kx_d)[None, :]
        self.iky = (1j * ky_d)[:, None]
        self.cell_area = self.dx * self.dy  # the mean cell area
        # a constant-coefficient bound of the Laplacian for the Stokes preconditioner: on mapped
        # rows the s-derivatives carry up to metric_max
        self.k2_bound = self.kx2 + self.metric_max ** 2 * self.ky2

    @property
    def min_row_width(self) -> float:
        return float(self.row_width.min())

    @property
    def row_stretch(self) -> float:
        """The largest relative change of width from one row to the next (periodic),
        ``max_j |dy_{j+1} / dy_j - 1|``: 0 on uniform rows."""
        w = self.row_width
        return float(np.abs(np.roll(w, -1) / w - 1.0).max())

    # transforms -------------------------------------------------------------------------------
    def hat(self, a: np.ndarray) -> np.ndarray:
        return self.fft.rfft2(a)

    def real(self, a_hat: np.ndarray) -> np.ndarray:
        return self.fft.irfft2(a_hat, self.shape).astype(self.dtype, copy=False)

    # operators ----------------------------------------------------------------------------------
    def dx_of_hat(self, a_hat: np.ndarray) -> np.ndarray:
        """d/dx of the field whose transform is ``a_hat``."""
        return self.real(self.ikx * a_hat)

    def dy_of_hat(self, a_hat: np.ndarray) -> np.ndarray:
        """d/dy = m d/ds of the field whose transform is ``a_hat``."""
        d = self.real(self.iky * a_hat)
        return d if self.metric is None else self.metric * d

    def dxy_of_hat(self, a_hat: np.ndarray) -> np.ndarray:
        d = self.real(self.ikx * self.iky * a_hat)
        return d if self.metric is None else self.metric * d

    def dyy_of_hat(self, a_hat: np.ndarray, a_s: np.ndarray | None = None) -> np.ndarray:
        """d2/dy2 = m^2 d2/ds2 + m m_s d/ds (``a_s``: d/ds of the field if already computed)."""
        d = self.real(-self.ky2 * a_hat)
        if self.metric is None:
            return d
        if a_s is None:
            a_s = self.real(self.iky * a_hat)
        return self.metric * (self.metric * d + self.metric_s * a_s)

    def gradient(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d/dx a, d/dy a)."""
        a_hat = self.hat(a)
        return self.dx_of_hat(a_hat), self.dy_of_hat(a_hat)

    def laplacian(self, a: np.ndarray) -> np.ndarray:
        a_hat = self.hat(a)
        if self.metric is None:
            return self.real(-self.k2 * a_hat)
        return self.real(-self.kx2 * a_hat) + self.dyy_of_hat(a_hat)

    def divergence(self, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
        """div F; on mapped rows ``m [d/dx (Y' F_x) + d/ds F_y]``."""
        if self.jacobian is None:
            return self.real(self.ikx * self.hat(fx) + self.iky * self.hat(fy))
        return self.metric * self.real(self.ikx * self.hat(self.jacobian * fx) + self.iky * self.hat(fy))

    def tensor_divergence(self, axx: np.ndarray, axy: np.ndarray, ayy: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
        """div of a symmetric tensor: ``(d_x a_xx + d_y a_xy, d_x a_xy + d_y a_yy)``."""
        if self.jacobian is None:
            axy_hat = self.hat(axy)
            return (self.real(self.ikx * self.hat(axx) + self.iky * axy_hat),
                    self.real(self.ikx * axy_hat + self.iky * self.hat(ayy)))
        return self.divergence(axx, axy), self.divergence(axy, ayy)

    def y_second_derivative_matrix(self) -> np.ndarray:
        """The dense ``ny x ny`` matrix of d2/dy2 on the rows (what :meth:`dyy_of_hat` applies
        column by column), for solves that are implicit in y on mapped rows."""
        ky = self.iky[:, 0].imag
        ky_full2 = self.ky2[:, 0]
        eye = np.eye(self.ny)
        e_hat = np.fft.fft(eye, axis=0)
        d_ss = np.fft.ifft(-ky_full2[:, None] * e_hat, axis=0).real
        d_s = np.fft.ifft(1j * ky[:, None] * e_hat, axis=0).real
        if self.metric is None:
            return d_ss
        m, m_s = self.metric[:, 0].astype(float), self.metric_s[:, 0].astype(float)
        return (m * m)[:, None] * d_ss + (m * m_s)[:, None] * d_s

    def helmholtz_solver(self, shift: float, coefficient: float) -> "HelmholtzSolver":
        """``(shift - coefficient (d_xx + d_yy))^{-1}`` on these rows (:class:`HelmholtzSolver`)."""
        return HelmholtzSolver(self, shift, coefficient)

    def row_sums(self, a: np.ndarray) -> np.ndarray:
        """int a dy at each x (column integrals), float64."""
        return (a * self.row_width[:, None]).sum(axis=0, dtype=np.float64)

    def integrate(self, a: np.ndarray) -> float:
        """int a dx dy (the rectangle rule in (x, s) is spectrally accurate for periodic fields)."""
        if self.metric is None:
            return float(a.sum(dtype=np.float64) * self.cell_area)
        return float((a * self._weights).sum(dtype=np.float64))

    def y_index(self, y_um: float) -> float:
        """The fractional row index of height ``y_um`` (linear between rows, periodic)."""
        y = float(y_um) % self.ly_um
        if self.y_axis is None:
            return y / self.dy
        return float(self.y_axis.s_of_y(np.array([y]))[0] / self.dy)


class HelmholtzSolver:
    """Solve ``(a - c (d_xx + d_yy)) z = r`` on mapped rows, exactly.

    Diagonal in k_x; in y the operator is the rows' own second derivative
    (:meth:`Grid.y_second_derivative_matrix`), a dense ``ny x ny`` matrix per k_x, inverted once
    and applied per call (two real right-hand sides for the real and imaginary parts). Used where
    a constant-coefficient bound in s would be wrong by the square of the refinement factor
    somewhere on the rows: the semi-implicit phi step and the Stokes preconditioner.
    """

    def __init__(self, grid: Grid, shift: float, coefficient: float):
        self.grid = grid
        kx2 = grid.kx2[0]
        a = np.eye(grid.ny)[None, :, :] * (shift + coefficient * kx2)[:, None, None] \
            - coefficient * grid.y_second_derivative_matrix()[None, :, :]
        self._inverse = np.linalg.inv(a)  # (nkx, ny, ny)

    def solve(self, *rs: np.ndarray) -> tuple[np.ndarray, ...] | np.ndarray:
        """z for each right-hand side r (one array in, one out; several solved in one product)."""
        g = self.grid
        r_hat = np.fft.rfft(np.stack(rs), axis=2).transpose(2, 1, 0)  # (nkx, ny, m)
        sol = np.matmul(self._inverse, np.concatenate([r_hat.real, r_hat.imag], axis=2))
        m = len(rs)
        z_hat = (sol[:, :, :m] + 1j * sol[:, :, m:]).transpose(2, 1, 0)  # (m, ny, nkx)
        z = np.fft.irfft(z_hat, n=g.nx, axis=2).astype(g.dtype, copy=False)
        return z[0] if m == 1 else tuple(z)
