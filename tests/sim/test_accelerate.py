"""Shorter ways to a steady state (:mod:`cellwet.sim.accelerate`) against the plain run."""

from dataclasses import replace

import pytest

from cellwet import CellwetError
from cellwet.sim.accelerate import run_two_stage
from cellwet.sim.model import CellModel
from cellwet.sim.results import run_scene, summarise
from cellwet.sim.scene import build_scene


def test_two_stage_carries_the_sweep_phase_and_stops_by_the_scene_rule():
    sc = build_scene("single_substrate", preset_name="standard",
                     sets={"adhesion_pN": 20.0, "max_time_s": 1.3})
    model, state, record, info = run_two_stage(sc.params, sc.numerics)
    coarse = CellModel(sc.params, replace(sc.numerics, dt_s=0.04))
    # 1.3 s at dt 0.04 = 32 or 33 coarse steps; the fine stage starts where the faces stood
    assert info["coarse_steps"] in (32, 33) and not info["coarse_steady"]
    assert model.numerics.dt_s == sc.numerics.dt_s
    assert coarse.sweep_steps * 2 == model.sweep_steps
    fine_steps = state.step
    assert state.sweep_step == (2 * info["coarse_steps"] + fine_steps) % model.sweep_steps
    assert record.stop_reason.startswith("time limit")


def test_two_stage_refuses_a_factor_that_does_not_divide_the_sweep():
    sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0})
    with pytest.raises(CellwetError, match="coarse_dt_factor"):
        run_two_stage(sc.params, sc.numerics, coarse_dt_factor=3)
    with pytest.raises(CellwetError, match="coarse_dt_factor"):
        run_two_stage(sc.params, sc.numerics, coarse_dt_factor=1.5)


@pytest.mark.slow
def test_two_stage_gives_the_plain_steady_state_within_a_tenth_of_a_percent():
    """Standard, one substrate at A = 20 pN: the two-stage run's steady speed and H_eff against
    the plain run from the cap (measured +0.03% and -0.02%, docs/performance.md)."""
    sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0})
    _, _, rec, plain = run_scene(sc)
    model, state, record, info = run_two_stage(sc.params, sc.numerics)
    fast = summarise(model, state, record, sc)
    assert rec.steady and record.steady and info["coarse_steady"]
    assert fast["speed_um_per_s"] == pytest.approx(plain["speed_um_per_s"], rel=1e-3)
    assert fast["effective_height_um"] == pytest.approx(plain["effective_height_um"], rel=1e-3)
    assert info["coarse_steps"] + state.step < plain["steps"]


def test_cap_start_has_the_contact_length_asked_and_the_area_A0():
    from cellwet.sim import observables
    from cellwet.sim.accelerate import cap_start

    sc = build_scene("single_substrate", preset_name="standard", sets={"adhesion_pN": 20.0})
    model = CellModel(sc.params, sc.numerics)
    young = observables.contact_length(model.initial_state().phi, model.grid, model.geometry.bottom_y_um)
    for target in (0.8 * young, 1.3 * young):
        st = cap_start(model, contact_length_um=target)
        got = observables.contact_length(st.phi, model.grid, model.geometry.bottom_y_um)
        assert got == pytest.approx(target, rel=1e-3)
        assert model.grid.integrate(st.phi) == pytest.approx(sc.params.area_um2, rel=1e-6)
    with pytest.raises(CellwetError, match="contact_length_um"):
        cap_start(model, contact_length_um=60.0)
