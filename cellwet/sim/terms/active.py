"""Active protrusive stress (paper Eq. 3), localised to the front half, the band and the interface:

``sigma^a = -eta_a G(psi) phi rho_a eps |grad phi|^2 n n = -eta_a G(psi) phi rho_a eps (grad phi)(grad phi)^T``

(docs/model.md, "Readings at a glance": no division by |grad phi|). For the whole-front variant (Fig. S8) ``G(psi)`` is
replaced by ``(1 - chi)``; for oscillating protrusion (Fig. S12) the stress is multiplied by a
periodic factor, :func:`oscillation_amplitude`.
"""

from __future__ import annotations

import numpy as np


def active_stress(phi: np.ndarray, phi_x: np.ndarray, phi_y: np.ndarray, band: np.ndarray,
                  polarity: np.ndarray, *, protrusion_coefficient: float,
                  interface_width_um: float, amplitude: float = 1.0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sigma_xx, sigma_xy, sigma_yy) of the active stress, pN/um."""
    pre = -(protrusion_coefficient * amplitude * interface_width_um) * band * phi * polarity
    return pre * phi_x * phi_x, pre * phi_x * phi_y, pre * phi_y * phi_y


def oscillation_amplitude(t_s: float, period_s: float | None, form: str = "raised") -> float:
    """The factor on the active stress: 1 for steady protrusion; for the oscillating variant
    (Fig. S12) one reading of the paper's ``sin(2 pi t / T)``:

    - ``"sin"``: ``sin(2 pi t/T)`` as printed; half of each cycle the stress reverses sign and
      pulls the front in (an active *contraction* in the band, which the model has nowhere else);
    - ``"raised"``: ``(1 + sin(2 pi t/T))/2``: protrusion modulated between none and full;
    - ``"rectified"``: ``max(0, sin(2 pi t/T))``: protrusion during half of each cycle, none in
      the other half.

    The paper reports a positive mean speed that rises with adhesion, which the literal sin does
    not give in this model (docs/model.md, "Oscillating protrusion").
    """
    if period_s is None:
        return 1.0
    s = float(np.sin(2.0 * np.pi * t_s / period_s))
    if form == "sin":
        return s
    if form == "raised":
        return 0.5 * (1.0 + s)
    if form == "rectified":
        return max(0.0, s)
    raise ValueError(f"oscillation form {form!r}")


# the cycle mean of each oscillation form's factor (Fig. S12): (1 + sin)/2 -> 1/2, sin -> 0,
# max(0, sin) -> 1/pi
OSCILLATION_CYCLE_MEAN = {"raised": 0.5, "sin": 0.0, "rectified": 1.0 / np.pi}


def mean_amplitude(period_s: float | None, form: str = "raised") -> float:
    """The factor of :func:`oscillation_amplitude` averaged over a cycle (1 without oscillation)."""
    return 1.0 if period_s is None else OSCILLATION_CYCLE_MEAN[form]
