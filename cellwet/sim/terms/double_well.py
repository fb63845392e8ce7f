"""The double-well function ``G(a) = 18 a^2 (1 - a)^2`` that three terms share: the tension's
``G(phi)`` (:mod:`cellwet.sim.terms.tension`), the adhesion well's ``G(chi)``
(:mod:`cellwet.sim.terms.adhesion`) and the protrusion band's ``G(psi)``
(:mod:`cellwet.sim.terms.active`, placed by :mod:`cellwet.sim.geometry`). For a tanh profile
``a = 1/2 (1 - tanh(3 d / w))``, ``int G(a) dd = w / 2`` (docs/model.md).
"""

from __future__ import annotations

import numpy as np


def double_well(a: np.ndarray) -> np.ndarray:
    """G(a) = 18 a^2 (1 - a)^2, minima at 0 and 1, int G(tanh profile) = width / 2."""
    return 18.0 * a * a * (1.0 - a) ** 2


def double_well_derivative(a: np.ndarray) -> np.ndarray:
    """G'(a) = 36 a (1 - a) (1 - 2 a)."""
    return 36.0 * a * (1.0 - a) * (1.0 - 2.0 * a)
