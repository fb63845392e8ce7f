"""Chambers: the mirror symmetry of the grid, the readings of the two faces' protrusion bands,
periodic forcing averaged over whole periods, the steady-state rule, and the contact line."""

from __future__ import annotations

import numpy as np
import pytest

from cellwet.sim import observables as obs
from cellwet.sim.geometry import cap_profile
from cellwet.sim.grid import Grid
from cellwet.sim.model import CellModel
from cellwet.sim.run import Observer, RunRecord, Sample, SteadyState, default_observers, run, whole_period_window
from cellwet.sim.scene import build_scene
from cellwet.sim.terms.active import oscillation_amplitude
from cellwet.sim.terms.double_well import double_well


def _band_integral_continuum(h_um: float, rule: str, eps: float = 2.0, lam: float = 2.0) -> float:
    """int over the chamber of the combined band, by fine quadrature of the paper's psi_B."""
    d = np.linspace(0.0, h_um, 400001)

    def g(dist):
        return double_well(0.5 + 0.5 * np.tanh(3 * ((eps + lam / 2) - dist) / lam))

    gb, gt = g(d), g(h_um - d)
    comb = {"sum": gb + gt, "max": np.maximum(gb, gt), "nearest": np.where(d <= h_um / 2, gb, gt),
            "bottom": gb}[rule]
    return float(np.trapezoid(comb, d))


@pytest.mark.parametrize("h_um", [4.0, 6.0, 10.0])
@pytest.mark.parametrize("rule", ["sum", "max", "nearest", "bottom"])
def test_each_band_rule_integrates_to_its_continuum_value_across_the_chamber(rule, h_um):
    # documented values (docs/model.md): at h = 6 sum 2.0 um, max and nearest 1.0 (the two bands
    # coincide on the mid-plane), bottom 1.0; at h = 4 nearest keeps only 0.013 um of band
    sc = build_scene("chamber", preset_name="standard", sets={"chamber_height_um": h_um, "band_rule": rule})
    model = CellModel(sc.params, sc.numerics)
    g, geo = model.grid, model.geometry
    inside = (g.y > geo.bottom_y_um) & (g.y < geo.top_y_um)
    grid_integral = float(geo.band[inside, 0].sum() * g.dy)
    assert grid_integral == pytest.approx(_band_integral_continuum(h_um, rule), abs=0.03)


def test_band_rules_agree_on_one_substrate():
    bands = []
    for rule in ("sum", "max", "nearest", "bottom"):
        sc = build_scene("single_substrate", preset_name="draft", sets={"band_rule": rule})
        bands.append(CellModel(sc.params, sc.numerics).geometry.band)
    for b in bands[1:]:
        np.testing.assert_array_equal(b, bands[0])


def test_chamber_box_is_mirror_symmetric_on_the_grid_at_every_preset_and_height():
    for pre in ("draft", "standard", "accurate"):
        for h in (4.0, 5.0, 6.0, 7.0, 8.0, 10.0):
            sc = build_scene("chamber", preset_name=pre, sets={"chamber_height_um": h, "chamber_start": "symmetric"})
            model = CellModel(sc.params, sc.numerics)
            g, geo = model.grid, model.geometry
            assert sc.numerics.face_sweep_period_s == 0.0  # a sweep has no discrete mirror
            assert geo.bottom_y_um + geo.top_y_um == pytest.approx(g.ly_um)
            mirror = (g.ny - np.arange(g.ny)) % g.ny
            for name in ("chi", "friction", "adhesion_potential", "band"):
                a = getattr(geo, name)
                assert np.abs(a - a[mirror]).max() < 1e-12 * max(1.0, np.abs(a).max()), (pre, h, name)
            phi = model.initial_state().phi
            assert np.abs(phi - phi[mirror]).max() < 1e-12


class _MirrorWatch(Observer):
    def __init__(self):
        self.worst = 0.0

    def __call__(self, model, state, info, record):
        g = model.grid
        mirror = (g.ny - np.arange(g.ny)) % g.ny
        self.worst = max(self.worst, float(np.abs(state.phi - state.phi[mirror]).max()))
        return None


def test_symmetric_chamber_stays_mirror_symmetric_to_1e6_through_120_s():
    # the symmetric state is linearly unstable (docs/investigations: roundoff grows ~e^(0.14 t)
    # and the cell turns lopsided after ~250 s): 120 s with the steady stop off, 3000 steps
    sc = build_scene("chamber", preset_name="draft", sets={"max_time_s": 120.0, "steady_window_s": 1000.0,
                                                           "chamber_start": "symmetric"})
    model = CellModel(sc.params, sc.numerics)
    watch = _MirrorWatch()
    _, rec = run(model, observers=default_observers(model) + [watch])
    assert rec.samples[-1].t_s == pytest.approx(120.0)
    assert watch.worst < 1e-6
    last = rec.samples[-1]
    assert last.contact_length_bottom_um == pytest.approx(last.contact_length_top_um, abs=1e-6)
    assert last.contact_length_bottom_um > 5.0


def test_oscillation_readings_and_their_cycle_means():
    t = np.linspace(0.0, 20.0, 20001)[:-1]
    mean = {f: np.mean([oscillation_amplitude(x, 20.0, f) for x in t]) for f in ("sin", "raised", "rectified")}
    assert mean["sin"] == pytest.approx(0.0, abs=1e-9)
    assert mean["raised"] == pytest.approx(0.5, abs=1e-9)
    assert mean["rectified"] == pytest.approx(1 / np.pi, abs=1e-4)
    assert oscillation_amplitude(3.0, None, "sin") == 1.0
    assert oscillation_amplitude(15.0, 20.0, "sin") == pytest.approx(-1.0)
    assert oscillation_amplitude(15.0, 20.0, "raised") == pytest.approx(0.0)


def test_summary_window_is_the_steady_rules_window_of_whole_pairs_of_periods():
    from cellwet.sim.run import has_whole_period_halves, steady_window

    assert whole_period_window(20.0, 300.0, None) == 20.0
    assert whole_period_window(20.0, 300.0, 20.0) == 40.0  # halves of one period each, not push/retract
    assert whole_period_window(20.0, 300.0, 10.0) == 20.0
    # the same window as the steady-state rule's (rounded up to whole pairs), not a shorter one
    for w, p in ((100.0, 20.0), (50.0, 15.0), (20.0, 8.0)):
        assert whole_period_window(w, 1000.0, p) == pytest.approx(steady_window(w, p))
    assert steady_window(50.0, 15.0) == pytest.approx(60.0)
    # never longer than the run; shorter than two periods: the elapsed time, without whole halves
    assert whole_period_window(20.0, 39.7, 20.0) == pytest.approx(39.7)
    assert whole_period_window(100.0, 90.0, 20.0) == pytest.approx(80.0)
    assert not has_whole_period_halves(39.7, 20.0)
    assert has_whole_period_halves(80.0, 20.0) and has_whole_period_halves(7.0, None)


def test_oscillating_run_averages_its_speed_over_whole_periods():
    from cellwet.sim.results import run_scene

    sc = build_scene("single_substrate", preset_name="draft",
                     sets={"oscillation_period_s": 10.0, "max_time_s": 40.0, "face_sweep_period_s": 0.0})
    *_, s = run_scene(sc)
    assert s["speed_window_s"] == pytest.approx(20.0)
    # each half holds one whole cycle: push and retract are never compared
    assert s["speed_scatter_um_per_s"] < 0.2 * abs(s["speed_um_per_s"])


def _record(speeds, dt=0.5):
    x, samples = 0.0, []
    for i, v in enumerate(speeds):
        samples.append(Sample(i * dt, x, 120.0, 4.0, 20.0, 15.0, None, 1.0, 0.0, 0.0))
        x += v * dt
    return RunRecord(samples=samples)


class _State:
    def __init__(self, t):
        self.t_s = t


def test_steady_rule_needs_three_agreeing_half_windows():
    rule = SteadyState(window_s=20.0, tol=2e-3, every_steps=1)
    # speed 0.15 until 20 s, then 0.09 for 20 s: the last two halves agree, the one before does not
    # (the rule waits for two windows, 40 s, to see the shape's trend)
    rec = _record([0.15] * 40 + [0.09] * 42)
    assert rule(None, _State(rec.samples[-1].t_s), None, rec) is None
    rec = _record([0.09] * 82)
    assert rule(None, _State(rec.samples[-1].t_s), None, rec) is not None


def test_contact_line_of_an_exact_cap_is_its_base_not_the_face():
    g = Grid(256, 128, 50.0, 25.0)
    for deg in (60.0, 90.0, 120.0):
        th = np.radians(deg)
        phi = cap_profile(g, x_c=25.0, base_y=3.0, radius=8.0, angle_rad=th, eps=0.6)
        face = 3.5  # the substrate's chi = 1/2 line, half a micron above the cell's base
        assert obs.cell_contact_line_y(phi, g, face) == pytest.approx(3.0, abs=0.02)
        a = obs.contact_angle(phi, g, face, margin_um=1.0)
        assert a["contact_angle_deg"] == pytest.approx(deg, abs=1.5)
        # the face line cuts the circle 0.5 um higher: cos(theta_face) = cos(theta) + 0.5 / R
        expected_face = np.degrees(np.arccos(np.cos(th) + 0.5 / 8.0))
        assert a["contact_angle_at_face_deg"] == pytest.approx(expected_face, abs=1.5)


def test_bottom_loaded_start_relaxes_to_equal_contacts_under_the_default_reading():
    # eta_a = 250 pN, bands summed: the bottom-loaded start (contacts 13.3 / 16.8 um) relaxes to
    # the mirror-symmetric 6 um state (docs/investigations/2026-12-24-chamber-stability.md)
    sc = build_scene("chamber", preset_name="draft", sets={"max_time_s": 60.0})
    assert sc.numerics.chamber_start == "bottom_loaded"
    model = CellModel(sc.params, sc.numerics)
    _, rec = run(model)
    first, last = rec.samples[0], rec.samples[-1]
    assert abs(first.contact_length_bottom_um - first.contact_length_top_um) > 3.0
    assert abs(last.contact_length_bottom_um - last.contact_length_top_um) < 0.5


def test_bottom_loaded_start_settles_on_the_bottom_heavy_side_under_the_printed_reading():
    # eta_a = 1000 pN, max: the symmetric 6 um state is unstable; the bottom-loaded start chooses the
    # bottom-heavy branch (standard, steady: 17.16 / 13.42 um at 136 s;
    # docs/investigations/2026-12-16-chamber-symmetry.md)
    sc = build_scene("chamber", preset_name="draft", sets={"max_time_s": 60.0, "protrusion_coefficient": 1000.0,
                                                           "band_rule": "max"})
    model = CellModel(sc.params, sc.numerics)
    _, rec = run(model)
    last = rec.samples[-1]
    assert last.contact_length_bottom_um > last.contact_length_top_um + 2.0
