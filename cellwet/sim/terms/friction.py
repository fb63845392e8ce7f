"""Substrate friction and damping (paper, F_fric):

``F_fric = -xi_s chi u - xi_d u``: a drag coefficient field ``xi(r) = xi_d + sum_s xi_s,s chi_s``
(pN s/um^3). The friction law that ties xi_s to adhesion lives in
:meth:`cellwet.sim.params.PhysicalParams.substrate_friction_Pa_s_per_um`.
"""

from __future__ import annotations

import numpy as np


def drag_coefficient(substrate_friction: np.ndarray, *, damping_Pa_s_per_um: float) -> np.ndarray:
    """xi(r) = xi_d + xi_s chi(r)."""
    return substrate_friction + damping_Pa_s_per_um
