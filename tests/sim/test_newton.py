"""The travelling-wave solver (cellwet.sim.newton) on cases with a known answer: the bistable
Nagumo front u_t = D u_xx + u (1 - u)(u - a), whose speed is c = sqrt(2 D) (1/2 - a), with a
simple stepper of its own; the static cap (v = 0) of the static_wetting scene."""

import numpy as np
import pytest
from scipy.linalg import solve_banded

from cellwet.sim.newton import shift_x, solve_fixed_point


def nagumo_stepper(*, n: int, length: float, diffusion: float, a: float, dt: float):
    """Semi-implicit Euler on [0, L] with no-flux ends: (1 - dt D d_xx) u' = u + dt u (1 - u)(u - a)."""
    dx = length / (n - 1)
    r = dt * diffusion / dx ** 2
    ab = np.zeros((3, n))
    ab[0, 1:] = -r
    ab[1, :] = 1 + 2 * r
    ab[2, :-1] = -r
    ab[0, 1] = ab[2, -2] = -2 * r  # the mirror ghost points of the no-flux ends

    def step(u):
        return solve_banded((1, 1), ab, u + dt * u * (1 - u) * (u - a))

    return np.linspace(0.0, length, n), step


def front_position(x, u):
    """Where u first falls through 1/2 (linear between grid points)."""
    i = int(np.argmax(u < 0.5))
    return float(x[i - 1] + (u[i - 1] - 0.5) / (u[i - 1] - u[i]) * (x[i] - x[i - 1]))


def nagumo_map(x, step, steps, dt):
    """G(u) = S_T(u) moved back so that its front is where u's is; v = the front's travel / T."""
    def advance(u):
        p0 = front_position(x, u)
        w = u
        for _ in range(steps):
            w = step(w)
        p1 = front_position(x, w)
        return np.interp(x + (p1 - p0), x, w), (p1 - p0) / (steps * dt)
    return advance


def test_newton_finds_the_nagumo_front_and_its_closed_form_speed():
    D, a, dt = 1.0, 0.25, 0.02
    x, step = nagumo_stepper(n=401, length=80.0, diffusion=D, a=a, dt=dt)
    advance = nagumo_map(x, step, steps=50, dt=dt)
    u0 = 0.5 * (1 - np.tanh((x - 30.0) / 4.0))  # a front twice too wide
    res = solve_fixed_point(advance, u0, speed_tol=1e-6, residual_tol=1e-7, max_newton=10)
    assert res.converged, res.message
    c = np.sqrt(2 * D) * (0.5 - a)
    assert res.speed == pytest.approx(c, rel=1e-2)
    # the same as time-stepping the same scheme to its travelling state
    u = u0.copy()
    for _ in range(int(60.0 / dt)):
        u = step(u)
    p0 = front_position(x, u)
    for _ in range(int(20.0 / dt)):
        u = step(u)
    v_steps = (front_position(x, u) - p0) / 20.0
    assert res.speed == pytest.approx(v_steps, rel=2e-3)
    # the profile is the exact one's, 1 / (1 + exp((x - x0) / sqrt(2 D)))
    x0 = front_position(x, res.x)
    exact = 1 / (1 + np.exp((x - x0) / np.sqrt(2 * D)))
    assert np.abs(res.x - exact).max() < 2e-2
    assert res.map_evaluations < 150


def test_a_map_without_a_fixed_point_is_reported_not_converged():
    res = solve_fixed_point(lambda u: (u + 1.0, 0.0), np.zeros(4), speed_tol=1e-3, max_newton=3)
    assert not res.converged and res.message


def test_shift_x_is_the_spectral_translation():
    lx, n = 10.0, 64
    x = np.arange(n) * lx / n
    f = np.exp(np.sin(2 * np.pi * x / lx))[None, :]
    np.testing.assert_allclose(shift_x(f, 0.37, lx_um=lx), np.exp(np.sin(2 * np.pi * (x - 0.37) / lx))[None, :],
                               atol=1e-12)
    np.testing.assert_allclose(shift_x(f, 3 * lx / n, lx_um=lx), np.roll(f, 3, axis=1), atol=1e-12)


def test_the_model_map_packs_steps_and_realigns():
    from cellwet import CellwetError
    from cellwet.sim.newton import model_period_map
    from cellwet.sim.scene import build_scene

    sc = build_scene("static_wetting", preset_name="draft", sets={"face_sweep_period_s": 0.0})
    g = model_period_map(sc.params, sc.numerics, period_s=0.4, u_scale_um_per_s=0.1)
    assert g.steps == 10 and g.period_s == pytest.approx(0.4)
    assert g.model.numerics.stokes_max_iter == 3 and g.model.numerics.stokes_tol < 1e-100
    s0 = g.model.initial_state()
    z = g.pack(s0.phi, s0.ux + 0.01, s0.uy)
    phi, ux, uy = g.unpack(z)
    assert np.array_equal(phi, s0.phi) and np.allclose(ux, 0.01)
    gz, v = g(z)
    assert gz.shape == z.shape and np.isfinite(gz).all()
    assert np.isfinite(v) and abs(v) < 1e-2  # the initial cap relaxes, it does not crawl
    from cellwet.sim.observables import centre_of_mass_x

    # the phase condition: G's phi has its centre of mass where z's had it
    assert centre_of_mass_x(g.unpack(gz)[0], g.model.grid) == pytest.approx(
        centre_of_mass_x(phi, g.model.grid), abs=1e-6)
    lab = build_scene("static_wetting", preset_name="paper")
    with pytest.raises(CellwetError, match="comoving"):
        model_period_map(lab.params, lab.numerics)


def test_the_direct_solve_runs_on_phi_alone_with_the_scenes_own_stokes_count():
    from cellwet.sim.newton import solve_travelling_wave
    from cellwet.sim.scene import build_scene

    sc = build_scene("static_wetting", preset_name="draft")
    out = solve_travelling_wave(sc, approach_s=5.0, max_newton=1, gmres_restart=2, fallback=False)
    assert out["phi_only"] and out["method"] == "newton"
    # the scene's own mean count over one period after the approach, rounded, within [1, stokes_max_iter]
    assert 1 <= out["stokes_iterations"] <= sc.numerics.stokes_max_iter
    # the settling map (settle_maps = 1) is counted; then 1 map, 1 or 2 GMRES products (no residual
    # check of its own: cellwet.sim.krylov) and 1 to 4 line-search maps
    assert 1 + 1 + 1 + 1 <= out["map_evaluations"] <= 1 + 1 + 2 + 4
    assert out["state"].phi.shape == out["state"].ux.shape and np.isfinite(out["speed_um_per_s"])
    # 5 s carried to the end of its face-sweep period, then one more period to count the sweeps
    assert out["period_s"] == pytest.approx(10.0)
    assert out["approach_s"] == pytest.approx(2 * out["period_s"], abs=sc.numerics.dt_s)


@pytest.mark.parametrize("key, value", [("stokes_iterations", 0), ("velocity_sweeps", 0), ("settle_maps", -1),
                                        ("approach_s", float("nan")), ("max_newton", 1.5)])
def test_the_direct_solve_refuses_a_bad_option_naming_it(key, value):
    from cellwet import CellwetError
    from cellwet.sim.newton import solve_travelling_wave
    from cellwet.sim.scene import build_scene

    with pytest.raises(CellwetError, match=f"newton: {key} = "):
        solve_travelling_wave(build_scene("static_wetting", preset_name="draft"), **{key: value})


@pytest.mark.slow
def test_the_direct_solve_finds_the_time_stepped_steady_speed_of_one_substrate():
    """Newton on phi alone, the map's Stokes count the scene's own (1 sweep per step at standard),
    against the scene time-stepped from the cap to its steady rule: the same speed within the steady
    rule's tolerance (measured: 0.030424 against 0.030425 um/s, 10 maps of 10 s)."""
    from cellwet.sim.newton import solve_travelling_wave
    from cellwet.sim.results import run_scene
    from cellwet.sim.scene import build_scene

    sc = build_scene("single_substrate", preset_name="standard")
    out = solve_travelling_wave(sc, approach_s=60.0, fallback=False)
    assert out["converged"] and out["method"] == "newton", out["message"]
    assert out["stokes_iterations"] == 1
    _model, _state, _record, summary = run_scene(sc)
    assert summary["steady"]
    assert out["speed_um_per_s"] == pytest.approx(summary["speed_um_per_s"], rel=sc.numerics.steady_tol)


@pytest.mark.slow
def test_the_direct_solve_finds_the_static_cap_at_rest_each_newton_step_cutting_the_residual_a_hundredfold():
    """The known answer: a cap without active stress is at rest (v = 0 by its mirror symmetry). At
    standard the cap has a steady state (time-stepped, phi moves less than 1.5e-4 per 10 s after
    200 s), and Newton finds it in 3 steps, each cutting the residual by about the GMRES forcing
    tolerance, 1e-2, as inexact Newton does (measured: ||F||_inf 1.6e-3 -> 2.3e-5 -> 2.4e-7 ->
    3.1e-10, speed -6e-12 um/s), its contact angle the time-stepped one's (90.267
    against 90.278 deg at 300 s; Young: 90 deg). At draft the cap has none: it goes unsteady after
    about 100 s (docs/investigations/2026-12-24-static-cap-newton.md)."""
    from cellwet.sim import observables as obs
    from cellwet.sim.model import CellModel
    from cellwet.sim.newton import solve_travelling_wave
    from cellwet.sim.scene import build_scene

    sc = build_scene("static_wetting", preset_name="standard")
    out = solve_travelling_wave(sc, approach_s=60.0, fallback=False)
    assert out["converged"] and out["method"] == "newton", out["message"]
    r = out["residual_norms"]
    assert r[-1] < 1e-8
    # linear at the forcing's rate: every step cuts ||F||_inf at least 20-fold (measured 70-100-fold)
    assert len(r) <= 5 and all(b <= a / 20.0 for a, b in zip(r[:-1], r[1:]))
    assert abs(out["speed_um_per_s"]) < 1e-9
    m = CellModel(sc.params, sc.numerics)
    geo = m.geometry_of(m.initial_state())
    angle = obs.contact_angle(out["state"].phi, m.grid, geo.bottom_y_um,
                              margin_um=sc.params.interface_width_um)["contact_angle_deg"]
    young = obs.young_cap(m.grid.integrate(out["state"].phi), sc.params.adhesion_pN, sc.params.tension_pN)
    assert angle == pytest.approx(young["contact_angle_deg"], abs=0.5)
