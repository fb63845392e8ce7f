"""The chamber's branch machinery (cellwet.sim.branches): the mirror, the stretched box, the symmetric
map, and the Newton solution as a steady state of the scene's own time-stepper."""

from dataclasses import replace

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim import observables as obs
from cellwet.sim.branches import (ChamberFamily, approach, mirror, odd_fraction, odd_power_iteration, pair_check,
                                  solve_at)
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


@pytest.mark.slow  # 41 s, the default tier's longest; the known linear cases below stay in it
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
    # power iteration on the odd part of the map settles on the same multiplier (0.7539 in the docs),
    # started from a mode that is not the leading one (an odd ramp in y)
    ramp = np.outer(np.linspace(-1.0, 1.0, fam.ny), np.ones(p.x.size // fam.ny))
    mu_odd, spread = odd_power_iteration(fam, p.x, h, ramp - mirror(ramp))
    assert spread < 0.02 and mu_odd == pytest.approx(mu.real, rel=0.02)


class _LinearMirrorFamily:
    """A linear map that commutes with the mirror: even perturbations grow by 1.5 per map, the odd
    direction o1 by 1.3, every other odd one by 0.7; the fixed point is a symmetric field."""
    ny, nx = 16, 8

    def __init__(self):
        rng = np.random.default_rng(3)
        even = rng.standard_normal((self.ny, self.nx))
        self.x_star = (even + mirror(even)).ravel()
        o = rng.standard_normal((self.ny, self.nx))
        o1 = (o - mirror(o)).ravel()
        self.o1 = o1 / np.linalg.norm(o1)

    def with_symmetry(self, symmetric):
        return self

    def __call__(self, x, h_um):
        dx = (np.asarray(x) - self.x_star).reshape(self.ny, self.nx)
        ev, od = 0.5 * (dx + mirror(dx)), (0.5 * (dx - mirror(dx))).ravel()
        along = (od @ self.o1) * self.o1
        return self.x_star + 1.5 * ev.ravel() + 1.3 * along + 0.7 * (od - along), 0.0


def test_power_iteration_on_the_odd_part_finds_the_leading_odd_multiplier_not_the_even_one():
    fam = _LinearMirrorFamily()
    start = np.random.default_rng(4).standard_normal((fam.ny, fam.nx))  # even and odd parts alike
    mu, spread = odd_power_iteration(fam, fam.x_star, 6.0, start)
    assert mu == pytest.approx(1.3, rel=1e-4) and spread < 1e-4
    with pytest.raises(CellwetError, match="no odd part"):
        odd_power_iteration(fam, fam.x_star, 6.0, fam.x_star.reshape(fam.ny, fam.nx))


class _RotatingFamily:
    """A linear map with a complex pair r e^(+-i theta) on a plane and 0.5 elsewhere."""
    ny, nx = 6, 4

    def __init__(self, r=1.08, theta=0.9):
        n = self.ny * self.nx
        q, _ = np.linalg.qr(np.random.default_rng(5).standard_normal((n, n)))
        block = np.diag(np.full(n, 0.5))
        block[:2, :2] = r * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        self.a = q @ block @ q.T
        self.x_star = np.random.default_rng(6).standard_normal(n)

    def with_symmetry(self, symmetric):
        return self

    def __call__(self, x, h_um):
        return self.x_star + self.a @ (np.asarray(x) - self.x_star), 0.0


def test_a_complex_pair_is_measured_on_the_map_from_its_eigenvector():
    fam = _RotatingFamily()
    w, v = np.linalg.eig(fam.a)
    k = int(np.argmax(np.abs(w)))
    mu, residual = pair_check(fam, fam.x_star, 6.0, v[:, k])
    assert mu == pytest.approx(1.08 * np.exp(0.9j), abs=1e-8) and residual < 1e-8
    # a vector that is not the pair's eigenvector: the plane is not invariant, and the residual says so
    wrong = v[:, k] + 0.3 * np.random.default_rng(7).standard_normal(v.shape[0])
    assert pair_check(fam, fam.x_star, 6.0, wrong)[1] > 0.05
    with pytest.raises(CellwetError, match="real mode"):
        pair_check(fam, fam.x_star, 6.0, np.real(v[:, k]))


class _CountingFamily(_RotatingFamily):
    """The rotating map, counting its calls."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def __call__(self, x, h_um):
        self.calls += 1
        return super().__call__(x, h_um)


def test_the_checks_on_the_map_take_the_states_image_once_for_all_and_give_the_same_answers():
    from cellwet.sim.branches import image, power_check

    fam = _CountingFamily()
    w, v = np.linalg.eig(fam.a)
    k = int(np.argmax(np.abs(w)))
    start = np.real(v[:, k])
    alone = (pair_check(fam, fam.x_star, 6.0, v[:, k]), power_check(fam, fam.x_star, 6.0, start),
             odd_power_iteration(fam, fam.x_star, 6.0, start.reshape(fam.ny, fam.nx) - mirror(
                 start.reshape(fam.ny, fam.nx))))
    calls_alone = fam.calls
    fam.calls = 0
    g0 = image(fam, fam.x_star, 6.0)
    shared = (pair_check(fam, fam.x_star, 6.0, v[:, k], g0=g0), power_check(fam, fam.x_star, 6.0, start, g0=g0),
              odd_power_iteration(fam, fam.x_star, 6.0, start.reshape(fam.ny, fam.nx) - mirror(
                  start.reshape(fam.ny, fam.nx)), g0=g0))
    assert shared == alone  # the same numbers, bit for bit
    assert calls_alone - fam.calls == 2  # three images of x mapped before, one now


def test_an_approach_that_goes_unstable_at_its_first_steps_is_run_again_at_half_the_step(monkeypatch):
    # the bridge's first steps at accurate under `printed` exceed the CFL limit (0.56 at h = 4 um);
    # the approach only makes Newton's start, so it halves its step there, down to an eighth
    import cellwet.sim.run as run_module

    fam = ChamberFamily(UNIT, preset="draft", h_max_um=8.0, period_s=2.0)
    real_run = run_module.run
    seen = []

    def flaky(model, st, observers, *a, **k):
        seen.append(model.numerics.dt_s)
        if len(seen) < 3:
            exc = run_module.SimulationError("simulation unstable at step 1: advective CFL number 0.56 exceeds 0.5")
            exc.state = replace(st, t_s=model.numerics.dt_s)
            raise exc
        return real_run(model, st, observers, *a, **k)

    monkeypatch.setattr(run_module, "run", flaky)
    dt = fam.scene(6.0).numerics.dt_s
    phi = approach(fam, 6.0, time_s=0.2)
    assert seen == pytest.approx([dt, dt / 2, dt / 4])
    assert np.isfinite(phi).all()
    # a stop later than the first second, or at an eighth of the step, is raised
    seen.clear()

    def late(model, st, observers, *a, **k):
        seen.append(model.numerics.dt_s)
        exc = run_module.SimulationError("unstable")
        exc.state = replace(st, t_s=5.0)
        raise exc

    monkeypatch.setattr(run_module, "run", late)
    with pytest.raises(run_module.SimulationError):
        approach(fam, 6.0, time_s=10.0)
    assert seen == pytest.approx([dt])
    seen.clear()

    def always(model, st, observers, *a, **k):
        seen.append(model.numerics.dt_s)
        exc = run_module.SimulationError("unstable")
        exc.state = replace(st, t_s=model.numerics.dt_s)
        raise exc

    monkeypatch.setattr(run_module, "run", always)
    with pytest.raises(run_module.SimulationError):
        approach(fam, 6.0, time_s=10.0)
    assert seen == pytest.approx([dt, dt / 2, dt / 4, dt / 8])
