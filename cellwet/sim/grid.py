"""Periodic grid, wavenumbers and spectral operators.

Arrays are indexed ``[iy, ix]`` (shape ``(ny, nx)``): y is the vertical (substrate-normal) axis.
Transforms go through one backend object: :class:`NumpyFFT` (a drop-in over :mod:`numpy.fft`, the
reference) or :class:`ScipyFFT` (the default: the same transforms to 1e-12 in a test, about 1.1x
faster per step at the standard grid, and it keeps float32 as float32 where numpy.fft computes in
float64; README, "Performance").

First derivatives zero the Nyquist mode (the derivative of a real field must be real); the
Laplacian keeps it. With that choice the discrete first derivative is skew-symmetric and the
discrete Stokes operator is symmetric positive definite, which the CG solver relies on.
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


@dataclass
class Grid:
    """A periodic ``nx x ny`` grid over ``lx_um x ly_um`` with spectral operators."""

    nx: int
    ny: int
    lx_um: float
    ly_um: float
    dtype: type = np.float64
    fft: object = field(default_factory=ScipyFFT)

    def __post_init__(self) -> None:
        self.dx = self.lx_um / self.nx
        self.dy = self.ly_um / self.ny
        self.shape = (self.ny, self.nx)
        self.x = (np.arange(self.nx) * self.dx).astype(self.dtype)
        self.y = (np.arange(self.ny) * self.dy).astype(self.dtype)
        self.X, self.Y = np.meshgrid(self.x, self.y)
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
        self.cell_area = self.dx * self.dy

    # transforms -------------------------------------------------------------------------------
    def hat(self, a: np.ndarray) -> np.ndarray:
        return self.fft.rfft2(a)

    def real(self, a_hat: np.ndarray) -> np.ndarray:
        return self.fft.irfft2(a_hat, self.shape).astype(self.dtype, copy=False)

    # operators ----------------------------------------------------------------------------------
    def gradient(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d/dx a, d/dy a)."""
        a_hat = self.hat(a)
        return self.real(self.ikx * a_hat), self.real(self.iky * a_hat)

    def laplacian(self, a: np.ndarray) -> np.ndarray:
        return self.real(-self.k2 * self.hat(a))

    def divergence(self, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
        return self.real(self.ikx * self.hat(fx) + self.iky * self.hat(fy))

    def integrate(self, a: np.ndarray) -> float:
        """int a dx dy (the rectangle rule is spectrally accurate for periodic fields)."""
        return float(a.sum(dtype=np.float64) * self.cell_area)
