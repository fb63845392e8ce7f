"""Physics checks on small grids: Young's law, area conservation, symmetry, guards."""


import numpy as np
import pytest

from cellwet.sim import observables as obs
from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams, preset
from cellwet.sim.results import run_scene
from cellwet.sim.run import SimulationError, run
from cellwet.sim.scene import build_scene


def test_young_cap_formula():
    cap = obs.young_cap(120.0, 20.0, 20.0)
    assert cap["contact_angle_deg"] == pytest.approx(90.0)
    # a half disc: area pi R^2 / 2
    assert cap["radius_um"] == pytest.approx(np.sqrt(240 / np.pi))
    assert cap["height_um"] == pytest.approx(cap["radius_um"])
    assert obs.young_cap(120.0, 40.0, 20.0)["contact_angle_deg"] == 0.0


def test_contact_angle_of_an_exact_cap():
    from cellwet.sim.geometry import cap_profile
    from cellwet.sim.grid import Grid

    g = Grid(256, 128, 50.0, 25.0)
    for deg in (60, 90, 120):
        phi = cap_profile(g, x_c=25.0, base_y=3.0, radius=8.0, angle_rad=np.radians(deg), eps=0.6)
        a = obs.contact_angle(phi, g, 3.0, margin_um=1.0)
        assert a["contact_angle_deg"] == pytest.approx(deg, abs=2.0)


@pytest.fixture(scope="module")
def static_a20():
    return run_scene(build_scene("static_wetting", preset_name="standard",
                                 sets={"adhesion_pN": 20.0, "max_time_s": 150.0}))


@pytest.mark.slow
def test_static_wetting_matches_young_at_90_degrees(static_a20):
    *_, s = static_a20
    assert abs(s["contact_angle_deg"] - 90.0) < 5.0
    assert s["speed_um_per_s"] == pytest.approx(0.0, abs=1e-3)  # a symmetric static cell does not drift


@pytest.mark.slow
def test_area_is_held_within_one_percent(static_a20):
    _, _, record, s = static_a20
    assert record.max_area_drift < 0.01
    areas = np.array([x.area_um2 for x in record.samples])
    assert np.abs(areas / 120.0 - 1).max() < 0.01


def test_polarity_reversal_gives_mirror_speed():
    out = {}
    for pol in (1, -1):
        sc = build_scene("single_substrate", preset_name="draft", sets={"polarity": pol, "max_time_s": 20.0})
        *_, s = run_scene(sc)
        out[pol] = s["speed_um_per_s"]
    assert out[1] > 0.02
    # the mirror image is exact up to where the whole-cell rolls round (measured 2e-5)
    assert out[-1] == pytest.approx(-out[1], rel=1e-3)


def test_blow_up_is_caught_at_once_with_a_diagnostic():
    model = CellModel(PhysicalParams(adhesion_pN=20.0), preset("draft", dt_s=2.0, max_time_s=200.0))
    with pytest.raises(SimulationError, match="step [0-9]+ .*dt_s") as exc:
        run(model)
    assert "step" in str(exc.value)


def test_chamber_scene_runs_and_has_top_contact():
    sc = build_scene("chamber", preset_name="draft", sets={"max_time_s": 6.0})
    *_, s = run_scene(sc)
    assert s["contact_length_top_um"] is not None and s["contact_length_top_um"] > 0
    assert s["effective_height_um"] < 6.0 + 0.5


@pytest.mark.parametrize("frame, sweep_s", [("lab", 0.0), ("comoving", 0.0), ("comoving", 0.8)])
def test_interrupted_run_resumes_to_the_same_state(tmp_path, frame, sweep_s):
    """Also with a face sweep of 20 steps, which the 4 s run wraps several times."""
    from cellwet.sim.run import Observer, default_observers, load_checkpoint

    class Interrupt(Observer):
        def __call__(self, model, state, info, record):
            if state.step == 60:
                raise KeyboardInterrupt

    n = preset("draft", max_time_s=4.0, frame=frame, face_sweep_period_s=sweep_s)
    model = CellModel(PhysicalParams(adhesion_pN=20.0), n)
    ref_state, ref_rec = run(model)
    ck = tmp_path / "ck.npz"
    obsv = default_observers(model, checkpoint=ck, checkpoint_every_s=1.0) + [Interrupt()]
    with pytest.raises(KeyboardInterrupt):
        run(model, observers=obsv)
    state, rec = load_checkpoint(ck)
    assert 0 < state.step <= 60
    final, rec = run(model, state, default_observers(model), rec)
    assert final.step == ref_state.step
    np.testing.assert_allclose(final.phi, ref_state.phi, atol=1e-12)
    assert final.frame_offset_um == pytest.approx(ref_state.frame_offset_um, abs=1e-12)
    assert final.sweep_step == ref_state.sweep_step
    assert [s.t_s for s in rec.samples] == pytest.approx([s.t_s for s in ref_rec.samples])
    assert [s.x_c_um for s in rec.samples] == pytest.approx([s.x_c_um for s in ref_rec.samples])


@pytest.mark.slow
def test_comoving_frame_holds_the_cell_on_the_grid_and_converges_to_the_lab_trajectory():
    """The same crawl in both frames. In the co-moving one the cell stands (nearly) still on the
    grid and its lab position is carried by the frame's offset; the two lab trajectories differ
    by the lab frame's O(dt^(1/2)) time-step error (measured 0.078 / 0.048 / 0.031 / 0.021 um at dt
    0.02 / 0.01 / 0.005 / 0.0025 s over 20 s) while the co-moving one hardly depends on dt."""
    runs = {}
    for dt in (0.02, 0.01):
        for frame in ("lab", "comoving"):
            model = CellModel(PhysicalParams(adhesion_pN=20.0),
                              preset("standard", max_time_s=20.0, frame=frame, dt_s=dt))
            state, rec = run(model)
            runs[dt, frame] = (state, np.array([s.x_c_um for s in rec.samples]), model.grid)
    state, x, grid = runs[0.01, "comoving"]
    travelled = x[-1] - x[0]
    assert travelled > 1.5
    # lab frame: the fields are rolled by whole cells; the co-moving grid drifts by under one cell
    lab_offset = runs[0.01, "lab"][0].frame_offset_um
    assert lab_offset == pytest.approx(round(lab_offset / grid.dx) * grid.dx)
    assert abs(obs.centre_of_mass_x(state.phi, grid) - x[0]) < grid.dx
    assert state.frame_offset_um == pytest.approx(travelled, abs=grid.dx)
    gap = {dt: np.abs(runs[dt, "lab"][1] - runs[dt, "comoving"][1]).max() for dt in (0.02, 0.01)}
    assert gap[0.01] < 0.8 * gap[0.02]
    co_change = np.abs(runs[0.02, "comoving"][1] - x).max()
    assert co_change < 0.5 * gap[0.01]


@pytest.mark.parametrize("protrusion", [0.0, 1000.0])
def test_symmetric_chamber_stays_mirror_symmetric(protrusion):
    # y -> 12.8 - y maps grid rows onto grid rows (dy = 0.8 um, faces centred at 3.4 and 9.4 um);
    # before the repulsion slab fix the cell left the bottom face (max |phi - mirror| = 0.86 after
    # 12 s). Chambers hold their faces (no sweep): a face between rows has no discrete mirror
    sc = build_scene("chamber", preset_name="draft", sets={"max_time_s": 8.0, "domain_y_um": 12.8, "ny": 16,
                                                           "protrusion_coefficient": protrusion,
                                                           "chamber_start": "symmetric"})
    model = CellModel(sc.params, sc.numerics)
    mirror = (16 - np.arange(16)) % 16
    s0 = model.initial_state()
    assert np.abs(s0.phi - s0.phi[mirror]).max() < 1e-12
    final, rec = run(model)
    assert np.abs(final.phi - final.phi[mirror]).max() < 1e-6
    last = rec.samples[-1]
    assert last.contact_length_bottom_um == pytest.approx(last.contact_length_top_um, abs=1e-6)
    assert last.contact_length_bottom_um > 5.0


def test_adhesion_wells_integrate_to_minus_a_on_any_grid():
    from cellwet.sim.terms.adhesion import adhesion_well
    from cellwet.sim.terms.double_well import double_well

    for preset_name in ("draft", "standard"):
        sc = build_scene("chamber", preset_name=preset_name, sets={"adhesion_pN": 30.0, "adhesion_top_pN": 10.0})
        model = CellModel(sc.params, sc.numerics)
        g = model.grid
        for s, a in zip(model.geometry.substrates, (30.0, 10.0)):
            w = adhesion_well(double_well(s.face_profile(g.y, sc.params.substrate_width_um, g.ly_um)),
                              adhesion_pN=a, dy_um=g.dy)
            assert w.sum() * g.dy == pytest.approx(-a, rel=1e-12)


@pytest.mark.slow
def test_young_error_at_a30_falls_with_the_interface_width():
    """Opt-in (about 11 min). At A = 30 pN (Young 60 deg) the static cap's angle at the cell's own
    contact line is 67.2 deg at eps = 2 um and 63.8 at eps = 1 um (docs/validation.md: the gap is
    the diffuse interface's and falls linearly with eps). At 10 pN the errors are too small to
    order (0.76 deg at eps = 2, 1.19 at eps = 1, measured 2026-12-21 by this test's earlier form,
    which asserted the 10 pN order from face-line angles of 5.5 / 4.3 deg)."""
    from cellwet.paper.validation import BASE_DX, refined_sets

    errors = {}
    for eps in (2.0, 1.0):
        sets = {**refined_sets(BASE_DX * eps / 2.0), "adhesion_pN": 30.0, "interface_width_um": eps,
                "substrate_width_um": eps / 2}
        *_, s = run_scene(build_scene("static_wetting", sets=sets))
        errors[eps] = s["contact_angle_deg"] - 60.0
    assert errors[2.0] > 5.0  # the diffuse interface's gap at the paper's eps
    assert 0.0 < errors[1.0] < errors[2.0] - 2.0  # about halved at half the width


def test_effective_height_moves_with_a_face_between_grid_rows():
    """A flat layer of cell (phi = 1 from the face up to y = 7 um, diffuse top) on a face moved by
    fractions of a row: H(x) must fall by the shift. The old chi < 1/2 row mask jumped by a whole
    row (0.39 um at standard); the cell-averaged accessible space follows the face to 2%."""
    from cellwet.sim.geometry import build_geometry
    from cellwet.sim.grid import Grid

    n = preset("standard")
    g = Grid(n.nx, n.ny, n.domain_x_um, n.domain_y_um)
    phi = 0.5 * (1 - np.tanh(3 * (g.Y - 7.0) / 2.0))
    heights, masked = [], []
    shifts = np.linspace(0.0, g.dy, 9)
    for s in shifts:
        geo = build_geometry(PhysicalParams(), preset("standard", substrate_thickness_um=3.0 + s), g)
        heights.append(obs.height_profile(phi, g, geo.chi_cells)[0])
        masked.append(float(np.where(geo.chi < 0.5, phi, 0).sum(axis=0)[0] * g.dy))
    steps = -np.diff(heights)
    np.testing.assert_allclose(steps, np.diff(shifts), rtol=0.02)
    assert np.max(np.abs(np.diff(masked))) > 0.5 * g.dy  # what the mask did


def test_cell_averaged_substrate_keeps_the_integral_and_moves_continuously():
    from cellwet.sim.geometry import row_profile
    from cellwet.sim.grid import Grid

    g = Grid(16, 64, 4.0, 25.0)
    step = lambda y0: (lambda y: 0.5 - 0.5 * np.tanh(3 * (y - y0) / 1.0))  # noqa: E731
    ints = [row_profile(step(3.0 + s), g, sampling="cell_average")[:, 0].sum() * g.dy
            for s in np.linspace(0, g.dy, 5)]
    # the integral of the slab grows exactly with the face position (midpoint rule, 32 per row)
    np.testing.assert_allclose(np.diff(ints), g.dy / 4, rtol=1e-3)
    pts = row_profile(step(3.0), g, sampling="point")
    np.testing.assert_array_equal(pts, pts[:, :1] * np.ones((1, g.nx)))


def test_pieces_of_a_cell_are_counted_across_the_periodic_wrap():
    phi = np.zeros((20, 40))
    phi[5:10, 0:4] = 1.0
    phi[5:10, 36:40] = 1.0  # the same cell, across the x wrap
    assert obs.count_pieces(phi) == 1
    phi[14:18, 15:20] = 1.0
    assert obs.count_pieces(phi) == 2
    assert obs.count_pieces(np.zeros((8, 8))) == 0
    phi[0, 30] = 1.0  # one point: a droplet, not a piece (under 2% of the points above 1/2)
    assert obs.count_pieces(phi) == 2
    assert obs.count_pieces(phi, min_fraction=0.0) == 3


def test_a_cell_that_splits_stops_the_run_with_a_message():
    from cellwet.sim.model import CellModel
    from cellwet.sim.run import DomainGuard, RunRecord, SimulationError

    sc = build_scene("single_substrate", preset_name="draft")
    model = CellModel(sc.params, sc.numerics)
    st = model.initial_state()
    guard = DomainGuard(every_steps=1)
    assert guard(model, st, None, RunRecord()) is None
    g = model.grid
    st.phi = st.phi * (np.abs(g.X - 0.5 * g.lx_um) > 0.6)  # cut the cell in two (one column)
    with pytest.raises(SimulationError, match="split into 2 pieces at t = "):
        guard(model, st, None, RunRecord())
    st.phi = np.zeros_like(st.phi)
    with pytest.raises(SimulationError, match="vanished"):
        guard(model, st, None, RunRecord())


def _record_of(speed_um_per_s, height_um, *, t_end_s=40.0, dt_s=0.5):
    from cellwet.sim.run import RunRecord, Sample

    rec = RunRecord()
    for t in np.arange(0.0, t_end_s + 1e-9, dt_s):
        rec.samples.append(Sample(t_s=float(t), x_c_um=speed_um_per_s * t, area_um2=100.0,
                                  effective_height_um=height_um(t), cell_length_um=26.0,
                                  contact_length_bottom_um=22.0, contact_length_top_um=None,
                                  stokes_iterations=1.0, stokes_residual=0.0,
                                  max_flow_um_per_s=1.0))
    return rec


def test_change_to_come_is_aitkens_extrapolation_of_a_geometric_approach():
    """q = q_inf + a r^n: after changes d and r d, what remains is r d r / (1 - r); a change that does
    not slow has no end; one that reverses, or falls below the floor, is bounded by itself."""
    from cellwet.sim.run import change_to_come

    for r in (0.3, 0.5, 0.9):
        q = [1.0 + 0.4 * r ** n for n in range(3)]  # three samples one window apart
        remaining = q[2] - 1.0
        assert change_to_come(q[1] - q[0], q[2] - q[1]) == pytest.approx(remaining, rel=1e-12)
    assert change_to_come(-2e-4, -2e-4) == float("inf")  # a creep at a constant rate
    assert change_to_come(1e-4, 2e-4) == float("inf")  # a growth
    assert change_to_come(2e-4, -1e-4) == pytest.approx(1e-4)  # a swing
    assert change_to_come(-2e-5, -2e-5, floor=5e-5) == pytest.approx(2e-5)  # too slow to matter


def test_steady_rule_does_not_pass_a_contact_creeping_just_under_its_limit():
    """A top contact shrinking at 0.8 of the rule's rate limit (shape_tol L per window), as the 8 um
    chamber's did at `accurate` on its way to letting go of the face, is not steady; the same
    contact settling by halves per window is, and a settled one is."""
    from types import SimpleNamespace

    from cellwet.sim.run import RunRecord, Sample, SteadyState

    L, tol, W = 20.0, 5e-4, 20.0
    limit_um_per_s = tol * L / W

    def rec_of(top):
        rec = RunRecord()
        for t in np.arange(0.0, 60.0 + 1e-9, 0.5):
            rec.samples.append(Sample(t_s=float(t), x_c_um=0.15 * t, area_um2=100.0, effective_height_um=5.0,
                                      cell_length_um=L, contact_length_bottom_um=15.0,
                                      contact_length_top_um=top(t), stokes_iterations=1.0,
                                      stokes_residual=0.0, max_flow_um_per_s=1.0))
        return rec

    creeping = lambda t: 5.15 - 0.8 * limit_um_per_s * t  # noqa: E731
    # settling: the change over each window half the one before, 0.8 of the limit in the last
    # (a / 8 over 40-60 s), so 0.8 of it still to come
    settling = lambda t: 5.0 + 6.4 * tol * L * 2.0 ** (-t / W)  # noqa: E731
    for top, steady in ((creeping, False), (settling, True), (lambda t: 5.0, True)):
        rule = SteadyState(W, 2e-3, 1, shape_tol=tol)
        rec = rec_of(top)
        said = rule(None, SimpleNamespace(t_s=60.0), None, rec)
        assert rec.steady is steady and (said is not None) is steady, top


def test_steady_rule_waits_for_a_shape_still_relaxing():
    """A constant speed with H_eff still settling 0.1% per window (halving per window) is not
    steady under the shape tolerance (the refined-rows run that stopped so moved 1.3% afterwards),
    but is under the old single tolerance; a settled shape is steady under both."""
    from types import SimpleNamespace

    from cellwet.sim.run import SteadyState

    state = SimpleNamespace(t_s=40.0)
    drifting = lambda t: 4.0 * (1.0 + 4e-3 * 2.0 ** (-t / 20.0))  # noqa: E731  (0.1% over the last 20 s)
    settled = lambda t: 4.0  # noqa: E731
    for shape_tol, height, steady in ((5e-4, drifting, False), (None, drifting, True),
                                      (5e-4, settled, True)):
        rule = SteadyState(20.0, 2e-3, 1, shape_tol=shape_tol)
        rec = _record_of(0.19, height)
        said = rule(None, state, None, rec)
        assert rec.steady is steady and (said is not None) is steady
    assert preset("standard").steady_shape_tol < preset("standard").steady_tol
    with pytest.raises(Exception, match="steady_shape_tol"):
        preset("standard", steady_shape_tol=0.0)


def test_the_steady_rules_speed_floor_is_a_small_part_of_a_slow_cells_tolerance():
    """A 0.03 um/s cell (the default reading's Figs. 2-3 speeds) whose half-window speeds swing by
    0.5% (1.5e-4 um/s) is not steady under the 0.2% rule: the floor, 2e-5 um/s, adds 0.07% of its
    speed. Under the floor of earlier releases, 2e-4 um/s (0.67% of it), the same run was steady."""
    from types import SimpleNamespace

    from cellwet.sim.run import RunRecord, Sample, SteadyState, default_observers

    speeds = {0: 0.03, 1: 0.03, 2: 0.03015, 3: 0.03}  # per 10 s half-window, t = 0-40 s

    def x_c(t):
        k = min(int(t // 10), 3)
        return sum(10.0 * speeds[i] for i in range(k)) + speeds[k] * (t - 10.0 * k)

    rec_of = lambda: RunRecord(samples=[  # noqa: E731
        Sample(t_s=float(t), x_c_um=x_c(t), area_um2=100.0, effective_height_um=5.0, cell_length_um=26.0,
               contact_length_bottom_um=22.0, contact_length_top_um=None, stokes_iterations=1.0,
               stokes_residual=0.0, max_flow_um_per_s=1.0) for t in np.arange(0.0, 40.0 + 1e-9, 0.5)])
    state = SimpleNamespace(t_s=40.0)
    for floor, steady in ((2e-5, False), (2e-4, True)):
        rec = rec_of()
        said = SteadyState(20.0, 2e-3, 1, speed_floor_um_per_s=floor)(None, state, None, rec)
        assert rec.steady is steady and (said is not None) is steady, floor
    n = preset("standard")
    assert n.steady_speed_floor_um_per_s == 2e-5
    model = SimpleNamespace(numerics=n)
    rule = [o for o in default_observers(model) if isinstance(o, SteadyState)][0]
    assert rule.floor == n.steady_speed_floor_um_per_s
    with pytest.raises(Exception, match="steady_speed_floor_um_per_s"):
        preset("standard", steady_speed_floor_um_per_s=-1e-5)
