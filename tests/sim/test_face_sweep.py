"""The face sweep (``Numerics.face_sweep_period_s``): the substrates and the cell carried across one
grid row per period, so that a steady window averages over where the faces fall between rows."""

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim.geometry import build_geometry
from cellwet.sim.grid import Grid
from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams, preset
from cellwet.sim.run import run, window_speed

CHAMBER = PhysicalParams(adhesion_pN=30.0, adhesion_top_pN=10.0, chamber_height_um=8.0)


@pytest.mark.parametrize("params", [PhysicalParams(), CHAMBER])
def test_geometry_offset_by_one_row_is_the_geometry_rolled_by_one_row(params):
    n = preset("standard", domain_y_um=25.0 if params.chamber_height_um is None else 14.0,
               ny=64 if params.chamber_height_um is None else 36)
    g = Grid(n.nx, n.ny, n.domain_x_um, n.domain_y_um)
    base = build_geometry(params, n, g)
    up = build_geometry(params, n, g, face_offset_um=g.dy)
    for name in ("chi", "chi_cells", "friction", "adhesion_potential", "band"):
        np.testing.assert_allclose(getattr(up, name), np.roll(getattr(base, name), 1, axis=0),
                                   atol=1e-12, err_msg=name)
    assert up.bottom_y_um == pytest.approx(base.bottom_y_um + g.dy)
    half = build_geometry(params, n, g, face_offset_um=0.5 * g.dy)
    assert not np.allclose(half.chi, base.chi)  # a fraction of a row is a new placement


def test_sweep_steps_compose_to_a_one_row_roll():
    """N spectral shifts of dy/N are the roll by one row the period ends with (up to the Nyquist
    row, which the shift leaves alone), so the sawtooth has no seam."""
    model = CellModel(PhysicalParams(), preset("draft", face_sweep_period_s=0.4))
    n = model.sweep_steps
    assert n == 10
    g = model.grid
    phi = model.initial_state().phi
    h = g.hat(phi)
    h[g.ny // 2] = 0.0  # without its Nyquist row
    smooth = g.real(h)
    shifted = smooth
    for _ in range(n):
        shifted = g.real(model._sweep_shift_hat * g.hat(shifted))
    np.testing.assert_allclose(shifted, np.roll(smooth, 1, axis=0), atol=1e-12)


def test_sweep_visits_every_placement_and_rolls_back():
    model = CellModel(PhysicalParams(adhesion_pN=20.0),
                      preset("draft", face_sweep_period_s=0.4, max_time_s=0.8))
    state = model.initial_state()
    offsets, faces = [], []
    for _ in range(2 * model.sweep_steps):
        state, _ = model.step(state)
        offsets.append(model.face_offset_um(state))
        faces.append(model.geometry_of(state).bottom_y_um)
    dy = model.grid.dy
    expect = (np.arange(1, 2 * model.sweep_steps + 1) % model.sweep_steps) * dy / model.sweep_steps
    np.testing.assert_allclose(offsets, expect, atol=1e-12)
    np.testing.assert_allclose(np.array(faces) - model.geometry.bottom_y_um, expect, atol=1e-12)
    assert state.sweep_step == 0
    # the cell moved with the faces and was rolled back with them: after whole periods it stands
    # where the unswept cell stands
    fixed = CellModel(PhysicalParams(adhesion_pN=20.0),
                      preset("draft", max_time_s=0.8, face_sweep_period_s=0.0))
    ref = fixed.initial_state()
    for _ in range(2 * model.sweep_steps):
        ref, _ = fixed.step(ref)
    y_c = [(s.phi * model.grid.Y).sum() / s.phi.sum() for s in (state, ref)]
    assert abs(y_c[0] - y_c[1]) < 0.05 * dy


def _mean_speed(sets, t0, t1):
    model = CellModel(PhysicalParams(adhesion_pN=20.0), preset("draft", max_time_s=t1, **sets))
    _, rec = run(model)
    return window_speed(rec.samples, t0, t1)


@pytest.mark.slow
def test_sweep_removes_most_of_the_placement_error():
    """The face moved by half a row: without the sweep the crawl over 10-20 s changes by several
    percent (measured 17.3% at draft's 80 x 64), with a 5 s sweep (two periods per window) by much
    less (0.27%)."""
    fixed = [_mean_speed({"substrate_thickness_um": 3.0 + s, "face_sweep_period_s": 0.0}, 10.0, 20.0)
             for s in (0.0, 0.195)]
    swept = [_mean_speed({"substrate_thickness_um": 3.0 + s, "face_sweep_period_s": 5.0}, 10.0, 20.0)
             for s in (0.0, 0.195)]
    d_fixed = abs(fixed[1] / fixed[0] - 1)
    d_swept = abs(swept[1] / swept[0] - 1)
    assert d_fixed > 0.04
    assert d_swept < 0.25 * d_fixed


@pytest.mark.parametrize("sets, match", [
    ({"face_sweep_period_s": 0.1}, "at least 4 steps"),
    ({"face_sweep_period_s": -1.0}, ">= 0"),
    ({"face_sweep_period_s": 10.0, "face_refinement": 4.0}, "set face_sweep_period_s=0"),
])
def test_bad_sweep_settings_are_refused(sets, match):
    with pytest.raises(CellwetError, match=match):
        preset("draft", **sets)


def test_sweep_period_is_whole_steps():
    n = preset("standard", dt_s=0.03)
    assert n.face_sweep_steps == 333 and n.face_sweep_period_steps_s == pytest.approx(9.99)


def test_sweep_and_oscillation_need_commensurate_periods():
    with pytest.raises(CellwetError, match="whole multiple.*set face_sweep_period_s=5 or 0"):
        CellModel(PhysicalParams(oscillation_period_s=25.0), preset("draft", face_sweep_period_s=10.0))
    model = CellModel(PhysicalParams(oscillation_period_s=30.0), preset("draft", face_sweep_period_s=10.0))
    assert model.averaging_period_s == 30.0


def test_mapped_rows_turn_a_presets_sweep_off():
    from cellwet.sim.scene import build_scene

    assert preset("standard").face_sweep_period_s == 10.0
    assert preset("standard", face_refinement=4.0).face_sweep_period_s == 0.0
    sc = build_scene("single_substrate", preset_name="standard", sets={"repulsion_refinement": 2.0})
    assert sc.numerics.face_sweep_period_s == 0.0
    assert build_scene("single_substrate", preset_name="standard").numerics.face_sweep_period_s == 10.0
