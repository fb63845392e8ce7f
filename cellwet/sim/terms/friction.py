"""Substrate friction and damping (paper, F_fric), and the friction law of Fig. 4.

``F_fric = -xi_s chi u - xi_d u``: a drag coefficient field ``xi(r) = xi_d + sum_s xi_s,s chi_s``
(pN s/um^3). Each substrate's ``xi_s`` follows a friction law of its adhesion A
(``PhysicalParams.friction_law``, :func:`substrate_friction_Pa_s_per_um`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cellwet.sim.params import PhysicalParams

# constant xi_s; linear xi_b + xi_l A/A_l; exponential xi_b + xi_e exp(A/A_e)
FRICTION_LAWS = ("constant", "linear", "exponential")


def substrate_friction_Pa_s_per_um(params: PhysicalParams, adhesion_pN: float) -> float:
    """Friction coefficient xi_s of a substrate with adhesion A under ``params.friction_law``.

    constant: ``xi_s``; linear: ``xi_b + xi_l A / A_l``; exponential: ``xi_b + xi_e exp(A / A_e)``
    (``friction_Pa_s_per_um``, ``friction_base_Pa_s_per_um``, ``friction_linear_Pa_s_per_um``,
    ``friction_linear_scale_pN``, ``friction_exp_Pa_s_per_um``, ``friction_exp_scale_pN``).
    """
    if params.friction_law == "constant":
        return params.friction_Pa_s_per_um
    if params.friction_law == "linear":
        return (params.friction_base_Pa_s_per_um
                + params.friction_linear_Pa_s_per_um * adhesion_pN / params.friction_linear_scale_pN)
    return (params.friction_base_Pa_s_per_um
            + params.friction_exp_Pa_s_per_um * math.exp(adhesion_pN / params.friction_exp_scale_pN))


def drag_coefficient(substrate_friction: np.ndarray, *, damping_Pa_s_per_um: float) -> np.ndarray:
    """xi(r) = xi_d + xi_s chi(r)."""
    return substrate_friction + damping_Pa_s_per_um
