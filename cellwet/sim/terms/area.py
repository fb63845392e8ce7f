"""Area conservation (Supplemental "Phase field model"):

``F_area = M_a (int phi dr - A0) grad(phi)``, the force of the energy ``M_a/2 (int phi - A0)^2``.
"""

from __future__ import annotations


def area_potential(area_um2: float, *, target_area_um2: float,
                   area_stiffness_pN_per_um: float) -> float:
    """mu_area = M_a (int phi - A0), a number uniform in space."""
    return area_stiffness_pN_per_um * (area_um2 - target_area_um2)
