"""Cell-substrate adhesion and repulsion (paper Eq. for H(phi, chi)):

``H = int phi^2 (phi - 2)^2 W(chi) dr``, ``dH/dphi = 4 phi (phi - 1)(phi - 2) W``,
``F_adh = (dH/dphi) grad(phi)``. The factor ``phi^2 (phi-2)^2`` is 1 at phi = 1 and its derivative
vanishes at phi = 0 and 1, so the force sits inside the interface. W (built in
:mod:`cellwet.sim.geometry`) holds the adhesion ``-2 A G(chi)/delta`` and the repulsion
``(g/2) chi(y + eps)``.
"""

from __future__ import annotations

import numpy as np


def adhesion_potential(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """mu_adh = 4 phi (phi - 1)(phi - 2) W, pN/um."""
    return 4.0 * phi * (phi - 1.0) * (phi - 2.0) * w

