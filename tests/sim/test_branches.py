"""The chamber's branch machinery (cellwet.sim.branches): the mirror, the stretched box, the symmetric
map, and the Newton solution as a steady state of the scene's own time-stepper."""

from dataclasses import replace

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim import observables as obs
from cellwet.sim.branches import ChamberFamily, approach, mirror, odd_fraction, solve_at
from cellwet.sim.model import CellModel, State
from cellwet.sim.run import default_observers, run

UNIT = {"protrusion_coefficient": 250.0, "band_rule": "sum"}


def test_mirror_is_an_involution_and_odd_fraction_measures_oddness():
    rng = np.random.default_rng(3)
    a = rng.standard_normal((16, 8))
    assert np.array_equal(mirror(mirror(a)), a)
    even, odd = a + mirror(a), a - mirror(a)
    assert odd_fraction(even) < 1e-15
    assert odd_fraction(odd) == pytest.approx(1.0)
    assert 0 < odd_fraction(a) < 1


def test_the_stretched_box_keeps_each_face_between_the_same_rows_at_every_height():
    fam = ChamberFamily(UNIT, preset="draft", h_max_um=10.0)
    places = []
    for h in (4.0, 5.3, 6.0, 7.77, 10.0):
        geo = fam.map_at(h).model.geometry
        dy = fam.map_at(h).model.grid.dy
        assert geo.top_y_um - geo.bottom_y_um == pytest.approx(h)
        places.append((geo.bottom_y_um / dy, geo.top_y_um / dy))
    assert np.allclose(places, places[0], atol=1e-9)
    # the mirror maps the faces onto each other: rows j and ny - j
    assert places[0][0] + places[0][1] == pytest.approx(fam.ny)
    with pytest.raises(CellwetError, match="box_factor"):
        ChamberFamily(UNIT, box_factor=1.2)


def test_the_unprojected_map_keeps_a_symmetric_chamber_symmetric():
    fam = ChamberFamily(UNIT, preset="draft", h_max_um=8.0, period_s=2.0)
    phi = fam.map_at(6.0).model.initial_state().phi
    assert odd_fraction(phi) < 1e-12
    gx, v = fam(phi.ravel(), 6.0)
    assert np.isfinite(v) and v > 0
    assert odd_fraction(gx.reshape(phi.shape)) < 1e-10


def test_the_newton_state_is_a_steady_state_of_the_scenes_own_time_stepper():
    # the residual Newton drives to zero is the time-stepper's: from the solution, 20 s of the
    # scene's plain steps (its own Stokes rule, not the map's) leave the speed and shape unchanged
    # (at standard: draft's symmetric state is not a stable one to step from)
    fam = ChamberFamily(UNIT, preset="standard", h_max_um=8.0, symmetric=True)
    h = 6.0
    p = solve_at(fam, approach(fam, h, time_s=60.0), h)
    sc = fam.scene(h)
    model = CellModel(sc.params, replace(sc.numerics, max_time_s=20.0))
    phi = p.x.reshape(model.grid.shape)
    ux, uy = fam.map_at(h).velocity(phi)
    st, rec = run(model, State(phi.copy(), ux, uy), [o for o in default_observers(model)
                                                     if type(o).__name__ != "SteadyState"])
    s = rec.samples
    v = np.polyfit([q.t_s for q in s[len(s) // 2:]], [q.x_c_um for q in s[len(s) // 2:]], 1)[0]
    assert v == pytest.approx(p.speed, rel=model.numerics.steady_tol)
    assert obs.effective_height(st.phi, model.grid, model.geometry.chi_cells) == pytest.approx(
        fam.observe(p.x, h)["effective_height_um"], rel=model.numerics.steady_shape_tol)


def test_arnoldi_and_the_map_agree_on_the_6um_chambers_leading_multiplier():
    # the default reading's symmetric 6 um state on the stretched box is stable (docs/continuation.md:
    # multiplier 0.7539 by Arnoldi, 0.7540 on the map); the leading mode is odd under the mirror
    from cellwet.sim.branches import power_check, stability

    fam = ChamberFamily(UNIT, preset="standard", h_max_um=10.0, symmetric=True)
    h = 6.0
    p = solve_at(fam, approach(fam, h, time_s=60.0), h)
    fam.settle_velocity(p.x, h)
    st = stability(fam, p.x, h, count=3)
    assert st.stable and st.growth_rate_per_s[0] == pytest.approx(-0.0565, abs=0.01)
    assert st.odd_fraction[0] > 0.99
    mu = complex(st.mu[0])
    assert abs(mu.imag) < 1e-9
    assert power_check(fam, p.x, h, st.modes[0]) == pytest.approx(mu.real, rel=0.02)
