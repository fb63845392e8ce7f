"""Eq. 6 of the paper applied to a simulated shape: the speed predicted from the integrated front
stress and the effective height (what every sweep result carries, and ``cellwet theory predict``)."""

from __future__ import annotations

import numpy as np

from cellwet.sim.geometry import polarity_field
from cellwet.sim.grid import Grid
from cellwet.sim.observables import centre_of_mass_x
from cellwet.sim.terms.active import active_stress, mean_amplitude


def front_stress_prediction(phi: np.ndarray, grid: Grid, params, geometry,
                            effective_height_um: float) -> dict:
    """Eq. 6 applied to a simulated shape: the integrated front stress
    ``lambda beta = -int sigma~_xx dx = -int int sigma_xx dx dy`` of ``phi`` (the model's Eq. 3
    stress, front half only through the polarity) and the shape's ``H_eff`` give
    ``v = lambda beta / (4 nu H_eff)``, signed by the polarity. An oscillating protrusion (Fig.
    S12) enters with its factor's cycle mean (:func:`cellwet.sim.terms.active.mean_amplitude`),
    the prediction for the cycle-mean speed."""
    phx, phy = grid.gradient(phi)
    xc = centre_of_mass_x(phi, grid)
    rho = polarity_field(grid, xc, params.polarity, params.interface_width_um)
    sxx, _, _ = active_stress(phi, phx, phy, geometry.band, rho,
                              protrusion_coefficient=params.protrusion_coefficient,
                              interface_width_um=params.interface_width_um,
                              amplitude=mean_amplitude(params.oscillation_period_s, params.oscillation_form))
    lam_beta = -grid.integrate(sxx)  # on mapped rows too (row widths, not the mean dy)
    v = lam_beta / (4 * params.viscosity_pN_s_per_um * effective_height_um)
    return {"lambda_beta_pN": lam_beta, "predicted_speed_um_per_s": params.polarity * v}
