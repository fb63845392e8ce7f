"""The analytical model of a fixed rectangular cell (main text Eqs. 4-6; Supplemental S4-S8).

Vertically averaging the simplified Stokes equation ``nu div(sigma_vis) - xi u + div(sigma_a) = 0``
over a rectangle of length L and height H gives Carlsson's 1D problem
``2 nu u'' - xi u + d(sigma~_xx)/dx = 0``, whose solution gives the cell speed

``v_c = -(1/(4 nu H)) int_{-L/2}^{L/2} sigma~_xx(x) sinh(kappa x) / sinh(kappa L/2) dx``,
``kappa = sqrt(xi / (2 nu))`` (Eq. 5),

and for a point stress ``sigma~_xx = -lambda beta delta(x - L/2^-)`` at the front,
``v_c = lambda beta / (4 nu H)`` (Eq. 6).
"""

from __future__ import annotations

import numpy as np


def carlsson_speed(x_um: np.ndarray, stress_pN: np.ndarray, *, length_um: float, height_um: float,
                   viscosity_pN_s_per_um: float, friction_Pa_s_per_um: float) -> float:
    """Eq. 5 for a sampled, vertically integrated stress profile sigma~_xx(x) (pN), x in
    [-L/2, L/2]; trapezoidal quadrature."""
    nu, xi, L, H = viscosity_pN_s_per_um, friction_Pa_s_per_um, length_um, height_um
    kappa = np.sqrt(xi / (2 * nu))
    x = np.asarray(x_um, float)
    s = np.asarray(stress_pN, float)
    if kappa * L / 2 < 1e-8:
        kernel = 2 * x / L  # sinh(k x)/sinh(k L/2) -> 2x/L
    else:
        kernel = np.sinh(kappa * x) / np.sinh(kappa * L / 2)
    return float(-np.trapezoid(s * kernel, x) / (4 * nu * H))


def point_stress_speed(*, band_width_um: float, stress_pN_per_um: float,
                       viscosity_pN_s_per_um: float, height_um: float) -> float:
    """Eq. 6: v_c = lambda beta / (4 nu H)."""
    return band_width_um * stress_pN_per_um / (4 * viscosity_pN_s_per_um * height_um)


def effective_height_from_profile(height_um: np.ndarray, dx_um: float) -> float:
    """H_eff = (1/L) int H(x) dx over the columns where the cell is present (H > 0)."""
    h = np.asarray(height_um, float)
    present = h > 0
    length = present.sum() * dx_um
    return float(h[present].sum() * dx_um / length) if length > 0 else 0.0
