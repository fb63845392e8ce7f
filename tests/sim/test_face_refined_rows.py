"""Rows refined at the substrate faces (``Numerics.face_refinement``): the mapped axis, the mapped
spectral operators against analytic derivatives and an assembled reference, the weighted symmetry
CG relies on, and a short run that keeps its area and its adhesion."""

import numpy as np
import pytest
import scipy.linalg
from test_spectral_operators import fourier_diff_matrix

from cellwet import CellwetError
from cellwet.sim.grid import FaceRefinedAxis, Grid
from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams, preset
from cellwet.sim.scene import build_scene
from cellwet.sim.stokes import SpectralPreconditioner, StokesOperator, solve_cg


def _axis(n=64, length=25.0, faces=(3.0,), r=4.0, w=0.6):
    return FaceRefinedAxis(length, n, faces, refinement=r, width_um=w)


def test_axis_crowds_rows_at_each_face_and_covers_the_box():
    ax = _axis(faces=(3.0, 9.0))
    assert ax.row_width.sum() == pytest.approx(25.0, rel=1e-4)
    np.testing.assert_allclose(ax.s_of_y(ax.y), np.arange(64) * ax.ds, atol=1e-10)
    assert np.all(np.diff(ax.y) > 0) and ax.y[0] == pytest.approx(0.0, abs=1e-12)
    # narrowest rows at the faces, the ratio to the widest close to the refinement asked for
    for f in (3.0, 9.0):
        assert abs(ax.y[np.argmin(np.abs(ax.y - f))] - f) < ax.row_width.max()
    assert ax.row_width.max() / ax.row_width.min() == pytest.approx(4.0, rel=0.05)
    # m = ds/dy is the derivative of s(y)
    h = 1e-6
    np.testing.assert_allclose(ax.metric, (ax.s_of_y(ax.y + h) - ax.s_of_y(ax.y - h)) / (2 * h), rtol=1e-6)


def test_mapped_derivatives_and_integral_converge_spectrally():
    """d/dy, the Laplacian, the divergence and the integral of a smooth field on rows crowded 4x
    at a face: the error falls by more than 10x per 1.5x rows (measured 6e-4, 3e-5, 2e-6 for d/dy
    at 64, 96, 128 rows)."""
    import scipy.special

    ky, kx = 2 * np.pi / 25.0, 2 * np.pi / 10.0
    errors = []
    for n in (64, 96, 128):
        g = Grid(32, n, 10.0, 25.0, y_axis=_axis(n=n))
        e = np.exp(np.sin(ky * g.Y))
        f = e * np.cos(kx * g.X)
        fx, fy = g.gradient(f)
        np.testing.assert_allclose(fx, -kx * e * np.sin(kx * g.X), atol=1e-9)
        lap_exact = (-kx ** 2 + ky ** 2 * (np.cos(ky * g.Y) ** 2 - np.sin(ky * g.Y))) * f
        col = np.broadcast_to(np.exp(np.sin(ky * g.y))[:, None], g.shape)
        errors.append([np.abs(fy - ky * np.cos(ky * g.Y) * f).max(),
                       np.abs(g.laplacian(f) - lap_exact).max(),
                       np.abs(g.divergence(f, f) - (fx + fy)).max(),
                       abs(g.integrate(col) / (250.0 * scipy.special.i0(1.0)) - 1)])
    errors = np.array(errors)
    assert np.all(errors[1:, :2] < 0.1 * errors[:-1, :2])
    assert errors[-1, 0] < 1e-5 and errors[:, 2].max() < 1e-12 and errors[-1, 3] < 1e-9


def test_mapped_stokes_operator_matches_the_assembled_reference_and_is_weighted_symmetric(rng):
    nx, ny, lx, ly = 12, 16, 6.0, 8.0
    ax = FaceRefinedAxis(ly, ny, [2.0], refinement=3.0, width_um=0.8)
    g = Grid(nx, ny, lx, ly, y_axis=ax)
    phi = 0.5 * (1 + np.tanh(3 * (2.0 - np.hypot(g.X - 3, g.Y - 3.5)) / 1.0))
    drag = 0.05 + 5 * (g.Y < 2.0)
    op = StokesOperator(g, 100 * phi, drag)
    dx = np.kron(np.eye(ny), fourier_diff_matrix(nx, lx))
    dy = np.diag(np.repeat(ax.metric, nx)) @ np.kron(fourier_diff_matrix(ny, ly), np.eye(nx))
    eta, xi = np.diag(100 * phi.ravel()), np.diag(drag.ravel())
    big = np.block([[xi - (dx @ (2 * eta) @ dx + dy @ eta @ dy), -(dy @ eta @ dx)],
                    [-(dx @ eta @ dy), xi - (dy @ (2 * eta) @ dy + dx @ eta @ dx)]])
    ux, uy = rng.standard_normal((2, ny, nx))
    lx_, ly_ = op.apply(ux, uy)
    np.testing.assert_allclose(np.concatenate([lx_.ravel(), ly_.ravel()]),
                               big @ np.concatenate([ux.ravel(), uy.ravel()]), rtol=1e-9, atol=1e-8)
    # self-adjoint in the inner product weighted by Y': W L symmetric positive definite
    w = np.diag(np.tile(np.repeat(1.0 / ax.metric, nx), 2))
    wl = w @ big
    np.testing.assert_allclose(wl, wl.T, atol=1e-8 * np.abs(wl).max())
    assert scipy.linalg.eigvalsh(wl).min() > 0
    # CG on the weighted system solves the unweighted equation
    rhs = rng.standard_normal((2, ny, nx))
    u_ref = np.linalg.solve(big, rhs.reshape(-1)).reshape(2, ny, nx)
    pc = SpectralPreconditioner(g, xi0=5.05, nu_phitilde=100.0, grad_div=1.0)
    z = np.zeros((ny, nx))
    cg = solve_cg(op, rhs[0], rhs[1], z, z, pc, tol=1e-11, max_iter=5000)
    assert cg.converged
    np.testing.assert_allclose(cg.ux, u_ref[0], atol=1e-7 * np.abs(u_ref).max())


def test_uniform_and_refinement_one_are_the_same_grid():
    a = CellModel(PhysicalParams(), preset("draft"))
    b = CellModel(PhysicalParams(), preset("draft", face_refinement=1.0))
    assert a.grid.y_axis is None and b.grid.y_axis is None
    np.testing.assert_array_equal(a.geometry.adhesion_potential, b.geometry.adhesion_potential)


@pytest.mark.parametrize("kw,word", [({"face_refinement": 0.5}, "face_refinement"),
                                     ({"face_refinement_width_um": 0.0}, "face_refinement_width_um")])
def test_bad_refinement_is_refused(kw, word):
    with pytest.raises(CellwetError, match=word):
        preset("standard", **kw)


def test_mapped_chamber_keeps_its_wells_area_and_symmetry():
    sc = build_scene("chamber", preset_name="standard",
                     sets={"chamber_height_um": 6.0, "face_refinement": 3.0, "ny": 40, "max_time_s": 2.0,
                           "chamber_start": "symmetric"})
    model = CellModel(sc.params, sc.numerics)
    g, geo = model.grid, model.geometry
    faces = [geo.bottom_y_um, geo.top_y_um]
    # rows crowd at both faces; each adhesion well integrates to -A on the mapped rows
    for f in faces:
        j = np.argmin(np.abs(g.y - f))
        assert g.row_width[j] < 0.5 * g.row_width.max()
    from cellwet.sim.terms.adhesion import adhesion_well
    from cellwet.sim.terms.double_well import double_well

    for s in geo.substrates:
        well = adhesion_well(double_well(s.face_profile(g.y, sc.params.substrate_width_um, g.ly_um)),
                             adhesion_pN=s.adhesion_pN, dy_um=g.row_width)
        assert (well[:] * g.row_width).sum() == pytest.approx(-s.adhesion_pN, rel=1e-12)
    from cellwet.sim.run import run

    final, rec = run(model)
    assert rec.max_area_drift < 0.01
    # a symmetric chamber on rows that are not mirror images of each other: the two contacts
    # still agree (the mapped rows resolve both faces alike)
    last = rec.samples[-1]
    assert last.contact_length_bottom_um == pytest.approx(last.contact_length_top_um, rel=0.02)


def test_rows_crowd_at_the_adhesive_and_repulsion_faces_asked_for():
    from cellwet.sim.model import row_map

    p = PhysicalParams(chamber_height_um=6.0, adhesion_top_pN=20.0)
    n = preset("standard", domain_y_um=12.5, ny=32)
    assert row_map(p, n) is None
    # the chamber's faces stand symmetrically in the 12.5 um box: (12.5 - 6) / 2 = 3.25 and 9.25 um
    ax = row_map(p, preset("standard", domain_y_um=12.5, ny=32, face_refinement=4.0))
    np.testing.assert_allclose(ax.faces, [3.25, 9.25])
    ax = row_map(p, preset("standard", domain_y_um=12.5, ny=32, face_refinement=4.0,
                           repulsion_refinement=2.0))
    eps = p.interface_width_um
    np.testing.assert_allclose(ax.faces, [3.25, 3.25 - eps, 9.25, 9.25 + eps])
    # the density at each face is its refinement, plus the tail of the bump eps away (0.4%/1%)
    np.testing.assert_allclose(ax.density(ax.faces), [4.0, 2.0, 4.0, 2.0], rtol=0.01)


def test_rows_too_crowded_for_the_interface_are_refused_naming_the_refinement():
    with pytest.raises(CellwetError, match="interface_width_um.*face_refinement / repulsion_refinement"):
        CellModel(PhysicalParams(), preset("draft", face_refinement=20.0, repulsion_refinement=20.0))


def test_rows_that_change_width_too_fast_are_refused():
    """16x at 192 rows (neighbouring rows 43% apart in width) put the steady speed 6-38% off the
    reference; it is refused before a run, naming the settings. 8x at 192 rows (23%) runs."""
    sets = {"adhesion_pN": 20.0, "ny": 192}
    bad = build_scene("single_substrate", preset_name="standard",
                      sets={**sets, "face_refinement": 16.0, "repulsion_refinement": 16.0})
    with pytest.raises(CellwetError, match=r"face_refinement = 16.*ny = 192.*43%.*raise ny"):
        CellModel(bad.params, bad.numerics)
    good = build_scene("single_substrate", preset_name="standard",
                       sets={**sets, "face_refinement": 8.0, "repulsion_refinement": 8.0})
    assert 0.2 < CellModel(good.params, good.numerics).grid.row_stretch < 0.25
    assert CellModel(PhysicalParams(), preset("standard")).grid.row_stretch == 0.0


def test_eq6_front_stress_is_the_same_on_mapped_and_uniform_rows():
    """lambda beta = -int sigma_xx of the same initial cell on uniform and on mapped rows agree
    (it used the mean row width, wrong on mapped rows)."""
    from cellwet.sim.front_stress import front_stress_prediction

    out = []
    for sets in ({"ny": 128}, {"ny": 128, "face_refinement": 8.0, "repulsion_refinement": 8.0}):
        sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0, **sets})
        model = CellModel(sc.params, sc.numerics)
        phi = model.initial_state().phi
        out.append(front_stress_prediction(phi, model.grid, sc.params, model.geometry, 4.0)["lambda_beta_pN"])
    assert out[0] > 0 and out[1] == pytest.approx(out[0], rel=0.02)


def test_helmholtz_solver_inverts_the_mapped_operator(rng):
    g = Grid(16, 32, 8.0, 10.0, y_axis=_axis(32, 10.0, (3.0,), r=4.0))
    r1, r2 = rng.standard_normal((2, 32, 16))
    solver = g.helmholtz_solver(2.5, 0.7)
    z1, z2 = solver.solve(r1, r2)
    for r, z in ((r1, z1), (r2, z2)):
        np.testing.assert_allclose(2.5 * z - 0.7 * g.laplacian(z), r, atol=1e-9)
    np.testing.assert_allclose(solver.solve(r1), z1, atol=1e-12)  # one in, one out


def test_rows_preconditioner_converges_where_the_spectral_bound_stalls():
    """From the initial state's forces, cold start: the spectral bound ``max(m)^2 k_s^2`` makes
    the steps too short in the cell body (residual 0.38 after 10 sweeps at 4x, 0.64 at 8x); the
    rows-exact preconditioner does not depend on the refinement (0.086 / 0.094). The forces are
    those of eta_a = 1000 pN (the reading ``printed``), where these numbers were measured; the
    default 250 pN's weaker active stress is an easier case for both."""
    from cellwet.sim.phasefield import phi_derivatives
    from cellwet.sim.stokes import relative_residual, solve_richardson

    out = {}
    for pc in ("spectral", "rows"):
        m = CellModel(PhysicalParams(adhesion_pN=20.0, protrusion_coefficient=1000.0, band_rule="max"),
                      preset("standard", ny=128, face_refinement=4.0, repulsion_refinement=4.0,
                             stokes_preconditioner=pc))
        st = m.initial_state()
        fx, fy, _ = m.forces(st.phi, phi_derivatives(m.grid, st.phi), 0.0, 25.0)
        op = m.operator(st.phi)
        res = solve_richardson(op, fx, fy, st.ux, st.uy, m.precond, tol=1e-14, max_iter=10)
        out[pc] = relative_residual(op, res.ux, res.uy, fx, fy)
    assert out["rows"] < 0.3 * out["spectral"]
    assert out["rows"] < 0.15
    with pytest.raises(CellwetError, match="stokes_preconditioner"):
        preset("standard", stokes_preconditioner="multigrid")
    with pytest.raises(CellwetError, match="stokes_preconditioner = rows: expected stokes_method"):
        preset("standard", stokes_preconditioner="rows", stokes_method="cg")
