"""The analytical model of a fixed rectangular cell (main text Eqs. 4-6; Supplemental S4-S8).

Vertically averaging the simplified Stokes equation ``nu div(sigma_vis) - xi u + div(sigma_a) = 0``
over a rectangle of length L and height H (with sigma_xy = 0 on all sides) gives Carlsson's 1D
problem for ``U(x) = int_0^H u_x dy``:

``2 nu U'' - xi U + d(sigma~_xx)/dx = 0``,  ``U(-L/2) = U(L/2) = v_c H``,  ``U'(-L/2) = U'(L/2)``,

whose solution gives the cell speed

``v_c = -(1/(4 nu H)) int_{-L/2}^{L/2} sigma~_xx(x) sinh(kappa x) / sinh(kappa L/2) dx``,
``kappa = sqrt(xi / (2 nu))`` (Eq. 5).

Limits: a point stress ``sigma~_xx = -lambda beta delta(x - L/2^-)`` gives
``v_c = lambda beta / (4 nu H)`` (Eq. 6); a highly viscous cell (kappa L << 1) gives the dipole
``v_c = -(1/(2 nu L H)) int x sigma~_xx dx``.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from cellwet import CellwetError


def decay_rate(*, viscosity_pN_s_per_um: float, friction_Pa_s_per_um: float) -> float:
    """kappa = sqrt(xi / (2 nu)) (1/um)."""
    if not (np.isfinite(viscosity_pN_s_per_um) and viscosity_pN_s_per_um > 0):
        raise CellwetError(f"theory: viscosity_pN_s_per_um must be a finite number > 0, got "
                           f"{viscosity_pN_s_per_um!r}")
    if not (np.isfinite(friction_Pa_s_per_um) and friction_Pa_s_per_um >= 0):
        raise CellwetError(f"theory: friction_Pa_s_per_um must be a finite number >= 0, got "
                           f"{friction_Pa_s_per_um!r}")
    return float(np.sqrt(friction_Pa_s_per_um / (2 * viscosity_pN_s_per_um)))


def carlsson_speed(x_um: np.ndarray, stress_pN: np.ndarray, *, length_um: float, height_um: float,
                   viscosity_pN_s_per_um: float, friction_Pa_s_per_um: float) -> float:
    """Eq. 5 for a sampled, vertically integrated stress profile sigma~_xx(x) (pN), x in
    [-L/2, L/2]; trapezoidal quadrature."""
    nu, L, H = viscosity_pN_s_per_um, length_um, height_um
    kappa = decay_rate(viscosity_pN_s_per_um=nu, friction_Pa_s_per_um=friction_Pa_s_per_um)
    x = np.asarray(x_um, float)
    s = np.asarray(stress_pN, float)
    if kappa * L / 2 < 1e-8:
        kernel = 2 * x / L  # sinh(k x)/sinh(k L/2) -> 2x/L
    else:
        kernel = np.sinh(kappa * x) / np.sinh(kappa * L / 2)
    return float(-np.trapezoid(s * kernel, x) / (4 * nu * H))


def dipole_speed(x_um, stress_pN, *, length_um: float, height_um: float,
                 viscosity_pN_s_per_um: float) -> float:
    """Highly viscous limit: v_c = -(1/(2 nu L H)) int x sigma~_xx dx."""
    x = np.asarray(x_um, float)
    return float(-np.trapezoid(x * np.asarray(stress_pN, float), x)
                 / (2 * viscosity_pN_s_per_um * length_um * height_um))


def point_stress_speed(*, band_width_um: float, stress_pN_per_um: float,
                       viscosity_pN_s_per_um: float, height_um: float) -> float:
    """Eq. 6: v_c = lambda beta / (4 nu H)."""
    for name, v in (("height_um", height_um), ("viscosity_pN_s_per_um", viscosity_pN_s_per_um),
                    ("band_width_um", band_width_um), ("stress_pN_per_um", stress_pN_per_um)):
        if not (np.isfinite(v) and v > 0):
            raise CellwetError(f"theory: {name} (--{name.replace('_', '-')}) must be a finite "
                               f"number > 0, got {v!r}")
    return band_width_um * stress_pN_per_um / (4 * viscosity_pN_s_per_um * height_um)


def solve_carlsson_bvp(stress_fn, *, length_um: float, height_um: float,
                       viscosity_pN_s_per_um: float, friction_Pa_s_per_um: float,
                       n: int = 4000) -> tuple[float, np.ndarray, np.ndarray]:
    """The 1D boundary-value problem solved by second-order finite differences, an independent
    check of Eq. 5. Unknowns: U at n+1 nodes and the speed v_c.

    ``2 nu U'' - xi U = -sigma'`` at interior nodes (sigma' by central differences of the
    stress evaluated at half nodes, so a stress step is integrated exactly);
    ``U_0 = U_n = v_c H``; ``U'(-L/2) = U'(L/2)`` with second-order one-sided differences.
    Returns (v_c, x, U).
    """
    nu, xi, L, H = viscosity_pN_s_per_um, friction_Pa_s_per_um, length_um, height_um
    x = np.linspace(-L / 2, L / 2, n + 1)
    h = x[1] - x[0]
    half = 0.5 * (x[1:] + x[:-1])
    s_half = np.asarray(stress_fn(half), float)
    rows, cols, vals = [], [], []
    rhs = np.zeros(n + 2)
    for i in range(1, n):
        rows += [i, i, i]
        cols += [i - 1, i, i + 1]
        vals += [2 * nu / h ** 2, -4 * nu / h ** 2 - xi, 2 * nu / h ** 2]
        rhs[i] = -(s_half[i] - s_half[i - 1]) / h
    v = n + 1  # index of v_c
    rows += [0, 0, n, n]
    cols += [0, v, n, v]
    vals += [1.0, -H, 1.0, -H]
    # U'(L/2) - U'(-L/2) = 0, one-sided second order
    r = n + 1
    rows += [r] * 6
    cols += [n, n - 1, n - 2, 0, 1, 2]
    vals += [1.5 / h, -2 / h, 0.5 / h, 1.5 / h, -2 / h, 0.5 / h]
    a = sparse.csr_matrix((vals, (rows, cols)), shape=(n + 2, n + 2))
    sol = spsolve(a.tocsc(), rhs)
    return float(sol[v]), x, sol[: n + 1]
