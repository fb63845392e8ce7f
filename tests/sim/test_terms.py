"""Each term's own module: the friction law of Fig. 4 (terms/friction.py) and the adhesion well
(terms/adhesion.py), as the geometry places them."""

import math

import numpy as np
import pytest

from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams
from cellwet.sim.scene import build_scene
from cellwet.sim.terms.adhesion import adhesion_well, substrate_well
from cellwet.sim.terms.double_well import double_well
from cellwet.sim.terms.friction import substrate_friction_Pa_s_per_um


@pytest.mark.parametrize("law, expected", [
    ("constant", lambda a: 5.0),
    ("linear", lambda a: 1.0 + 5.0 * a / 1.0),
    ("exponential", lambda a: 1.0 + 1.0 * math.exp(a / 7.0)),
])
def test_the_friction_law_gives_each_substrate_the_friction_of_its_own_adhesion(law, expected):
    p = PhysicalParams(friction_law=law, adhesion_pN=10.0, adhesion_top_pN=25.0, chamber_height_um=6.0)
    assert substrate_friction_Pa_s_per_um(p, 10.0) == pytest.approx(expected(10.0), rel=1e-15)
    sc = build_scene("chamber", preset_name="draft",
                     sets={"friction_law": law, "adhesion_pN": 10.0, "adhesion_top_pN": 25.0})
    assert sc.params.chamber_height_um == 6.0
    geo = CellModel(sc.params, sc.numerics).geometry
    assert [s.friction_Pa_s_per_um for s in geo.substrates] == [
        pytest.approx(expected(10.0), rel=1e-15), pytest.approx(expected(25.0), rel=1e-15)]
    # inside each slab (chi = 1 to 1e-4 in a 3 um slab) the friction field is that substrate's xi_s
    y = geo.grid.y
    inside_bottom = np.argmin(abs(y - 0.5 * geo.bottom_y_um))
    inside_top = np.argmin(abs(y - 0.5 * (geo.top_y_um + geo.grid.ly_um)))
    assert geo.friction[inside_bottom, 0] == pytest.approx(expected(10.0), rel=1e-3)
    assert geo.friction[inside_top, 0] == pytest.approx(expected(25.0), rel=1e-3)


def test_a_substrate_well_is_the_normalised_adhesion_plus_the_repulsion():
    y = np.linspace(0.0, 10.0, 201)
    dy = y[1] - y[0]
    face = 0.5 - 0.5 * np.tanh(3.0 * (y - 3.0) / 1.0)
    slab = 0.5 - 0.5 * np.tanh(3.0 * (y - 1.0) / 1.0)
    w = substrate_well(double_well(face), slab, adhesion_pN=20.0,
                       repulsion_pN_per_um=5000.0, dy_um=dy)
    adh = adhesion_well(double_well(face), adhesion_pN=20.0, dy_um=dy)
    assert (adh * dy).sum() == pytest.approx(-20.0, rel=1e-12)
    np.testing.assert_allclose(w, adh + 2500.0 * slab, rtol=1e-13, atol=1e-12)
