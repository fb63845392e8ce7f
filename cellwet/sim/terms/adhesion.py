"""Cell-substrate adhesion and repulsion (paper Eq. for H(phi, chi)): the well W and its force.

``H = int phi^2 (phi - 2)^2 W(chi) dr``, ``dH/dphi = 4 phi (phi - 1)(phi - 2) W``,
``F_adh = (dH/dphi) grad(phi)``. The factor ``phi^2 (phi-2)^2`` is 1 at phi = 1 and its derivative
vanishes at phi = 0 and 1, so the force sits inside the interface.

The well of one substrate is ``W(chi) = -2 A G(chi)/delta + (g/2) chi(y + eps)`` (the top
substrate: eps -> -eps): the adhesion, held to ``int W dy = -A`` per contact length on the grid
(:func:`adhesion_well`), and the repulsion of a slab moved eps into the substrate. The substrates'
profiles on the grid come from :mod:`cellwet.sim.geometry`, which sums the wells of a scene's
substrates (:func:`substrate_well`).
"""

from __future__ import annotations

import numpy as np


def adhesion_potential(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """mu_adh = 4 phi (phi - 1)(phi - 2) W, pN/um."""
    return 4.0 * phi * (phi - 1.0) * (phi - 2.0) * w


def adhesion_well(face_g: np.ndarray, *, adhesion_pN: float, dy_um) -> np.ndarray:
    """The adhesive part of W for one face, ``-2 A G(chi)/delta``, normalised on the grid:
    ``-A G / (sum_y G dy)``, from ``face_g`` = G(chi) of the face on the grid
    (:func:`~cellwet.sim.terms.double_well.double_well` of its profile).

    In the continuum ``int -2A G(chi)/delta dy = -A`` (G = chi^2 (1-chi)^2, chi a tanh of width
    delta/3). The well is narrower than the grid at coarse spacing, so its rectangle-rule integral
    depends on where the face falls between grid rows: -40 and -11 pN instead of -30 for the two
    faces of a 6 um chamber on the 64-row draft grid, -29.2 and -31.8 at standard. That breaks the
    symmetry of a symmetric chamber (the cell left the bottom face for the top one). The well is
    therefore scaled so that its discrete integral is exactly ``-A``. ``dy_um`` is the row width,
    a number or one per row (mapped rows); W depends on y only (a 2D ``face_g`` is normalised by
    its first column).
    """
    col = face_g[:, 0] if face_g.ndim == 2 else face_g
    norm = float((col * dy_um).sum())
    return -adhesion_pN * face_g / norm if norm > 0 else np.zeros_like(face_g)


def substrate_well(face_g: np.ndarray, repulsion_chi: np.ndarray, *, adhesion_pN: float,
                   repulsion_pN_per_um: float, dy_um) -> np.ndarray:
    """W of one substrate, pN/um: ``-A G / (sum_y G dy) + (g/2) chi(y + eps)``.

    ``face_g`` is G(chi) of the adhesive face on the grid, ``repulsion_chi`` the substrate's chi
    with its face moved eps into the substrate (``Substrate.chi(..., shift=eps)``).
    """
    return (adhesion_well(face_g, adhesion_pN=adhesion_pN, dy_um=dy_um)
            + 0.5 * repulsion_pN_per_um * repulsion_chi)
