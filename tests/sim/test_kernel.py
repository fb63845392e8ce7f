"""The fused and the compiled steps (:mod:`cellwet.sim.kernel`, :mod:`cellwet.sim.kernel_compiled`)
compute the plain step's trajectory to round-off."""

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim.grid import NumpyFFT, ScipyFFT
from cellwet.sim.model import CellModel
from cellwet.sim.scene import build_scene
from cellwet.sim.stokes import _dot


def _trajectory(scene, kernel: str, steps: int):
    model = CellModel(scene.params, scene.numerics, kernel=kernel)
    state = model.initial_state()
    iters, res = [], []
    for _ in range(steps):
        state, info = model.step(state)
        iters.append(info.stokes_iterations)
        res.append(info.stokes_residual)
    return model, state, iters, res


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("name,preset,sets,steps", [
    # one substrate, swept faces, co-moving frame: through a whole 1 s sweep period (50 steps)
    ("single_substrate", "standard", {"adhesion_pN": 20.0, "face_sweep_period_s": 1.0}, 120),
    ("chamber", "standard", {"chamber_height_um": 6.0}, 120),
    # unswept, semi-implicit (the symmetric start has the sweep off)
    ("chamber", "standard", {"chamber_height_um": 6.0, "chamber_start": "symmetric"}, 60),
    # the paper's numerics (explicit phi, lab frame, phitilde 2 without grad-div) on a small box
    ("single_substrate", "paper", {"adhesion_pN": 20.0, "nx": 64, "ny": 64, "dt_s": 0.02}, 40),
])
@pytest.mark.parametrize("kernel", ["fused", "compiled"])
def test_fused_step_gives_the_plain_trajectory_to_round_off(name, preset, sets, steps, kernel):
    sc = build_scene(name, preset_name=preset, sets=sets)
    fused, a, it_a, res_a = _trajectory(sc, kernel, steps)
    plain, b, it_b, res_b = _trajectory(sc, "plain", steps)
    assert fused.kernel == kernel and plain.kernel == "plain"
    assert it_a == it_b
    np.testing.assert_allclose(res_a, res_b, rtol=1e-9)
    for f in ("phi", "ux", "uy"):
        assert _rel(getattr(a, f), getattr(b, f)) < 1e-10, f
    assert a.frame_offset_um == pytest.approx(b.frame_offset_um, rel=1e-10, abs=1e-12)
    assert a.sweep_step == b.sweep_step
    # the trajectory moved: the comparison is not one of two resting states
    assert _rel(a.phi, fused.initial_state().phi) > 1e-3


def test_fused_kernels_fall_back_where_they_do_not_apply():
    sc = build_scene("single_substrate", preset_name="draft", sets={"stokes_method": "cg"})
    assert CellModel(sc.params, sc.numerics).kernel == "plain"
    assert CellModel(sc.params, sc.numerics, kernel="compiled").kernel == "plain"
    sc = build_scene("single_substrate", preset_name="draft")
    assert CellModel(sc.params, sc.numerics, fft=NumpyFFT()).kernel == "plain"
    assert CellModel(sc.params, sc.numerics).kernel == "compiled"
    assert CellModel(sc.params, sc.numerics, fft=ScipyFFT()).kernel == "compiled"
    assert CellModel(sc.params, sc.numerics, kernel="fused").kernel == "fused"
    assert CellModel(sc.params, sc.numerics, kernel="plain").kernel == "plain"
    with pytest.raises(CellwetError, match="kernel"):
        CellModel(sc.params, sc.numerics, kernel="fast")


def test_dot_is_the_plain_sum_of_products(rng):
    a, b = rng.normal(size=(2, 33, 17))
    assert _dot(a, b) == pytest.approx(float(np.sum(a * b)), rel=1e-13)


@pytest.mark.parametrize("name,sets", [("single_substrate", {"adhesion_pN": 20.0}),
                                       ("chamber", {"chamber_height_um": 6.0, "face_sweep_period_s": 10.0})])
def test_sweep_geometries_on_two_columns_equal_those_on_the_grid(name, sets):
    from cellwet.sim.geometry import build_geometry
    from cellwet.sim.model import State

    sc = build_scene(name, preset_name="standard", sets=sets)
    model = CellModel(sc.params, sc.numerics)
    phi = model.initial_state().phi
    for j in (1, 137, model.sweep_steps - 1):
        st = State(phi, phi, phi, sweep_step=j)
        geo = model.geometry_of(st)
        ref = build_geometry(sc.params, sc.numerics, model.grid, face_offset_um=model.face_offset_um(st))
        assert geo.grid is model.grid
        for f in ("chi", "chi_cells", "friction", "adhesion_potential", "band"):
            np.testing.assert_array_equal(getattr(geo, f), getattr(ref, f), err_msg=f)
        assert geo.bottom_y_um == ref.bottom_y_um and geo.top_y_um == ref.top_y_um


def test_compiled_step_follows_the_fused_one_through_an_active_chamber_with_oscillation():
    # the oscillating protrusion (amplitude 0 half of each cycle: the active terms switched off)
    sc = build_scene("chamber", preset_name="draft",
                     sets={"chamber_height_um": 6.0, "oscillation_period_s": 0.8, "oscillation_form": "rectified",
                           "face_sweep_period_s": 0.8})
    _, a, it_a, _ = _trajectory(sc, "compiled", 60)
    _, b, it_b, _ = _trajectory(sc, "fused", 60)
    assert it_a == it_b
    for f in ("phi", "ux", "uy"):
        assert _rel(getattr(a, f), getattr(b, f)) < 1e-10, f


def test_pocketfft_transforms_equal_scipy_fft(rng):
    import scipy.fft

    from cellwet.sim.kernel import c2r, r2c

    a = rng.normal(size=(3, 16, 12))
    h = r2c(a)
    np.testing.assert_array_equal(h, scipy.fft.rfft2(a, axes=(-2, -1)))
    np.testing.assert_array_equal(c2r(h, (16, 12)), scipy.fft.irfft2(h, s=(16, 12), axes=(-2, -1)))
    assert a.shape == (3, 16, 12) and np.array_equal(c2r(r2c(a), (16, 12)).round(12), a.round(12))


def test_compiled_step_follows_the_fused_one_with_explicit_phi_under_the_face_sweep():
    sc = build_scene("single_substrate", preset_name="draft",
                     sets={"adhesion_pN": 20.0, "phase_field_scheme": "explicit", "dt_s": 0.005,
                           "face_sweep_period_s": 0.2})
    model, a, it_a, _ = _trajectory(sc, "compiled", 100)
    _, b, it_b, _ = _trajectory(sc, "fused", 100)
    assert model.sweep_steps == 40 and it_a == it_b
    for f in ("phi", "ux", "uy"):
        assert _rel(getattr(a, f), getattr(b, f)) < 1e-10, f


def test_auto_kernel_takes_the_fused_step_where_numba_does_not_import(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "numba", None)  # import numba -> ImportError
    monkeypatch.delitem(sys.modules, "cellwet.sim.kernel_compiled", raising=False)
    sc = build_scene("single_substrate", preset_name="draft")
    assert CellModel(sc.params, sc.numerics).kernel == "fused"
    with pytest.raises(CellwetError, match="needs numba"):
        CellModel(sc.params, sc.numerics, kernel="compiled")
