"""Membrane tension (Supplemental "Phase field model"):

``H_ten = int gamma/2 [eps |grad phi|^2 + G(phi)/eps] dr``, so the chemical potential is

``mu_ten = dH_ten/dphi = gamma (-eps lap(phi) + G'(phi)/eps)``

and the force is ``F_mem = mu_ten grad(phi)`` (pN/um^2).
"""

from __future__ import annotations

import numpy as np

from cellwet.sim.terms.double_well import double_well_derivative


def tension_potential(phi: np.ndarray, lap_phi: np.ndarray, *, tension_pN: float,
                      interface_width_um: float) -> np.ndarray:
    """mu_ten = gamma (-eps lap(phi) + G'(phi)/eps), pN/um."""
    eps = interface_width_um
    return tension_pN * (-eps * lap_phi + double_well_derivative(phi) / eps)
