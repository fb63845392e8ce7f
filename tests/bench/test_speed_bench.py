"""The speed benchmarks (``cellwet bench --suite profile|speed|map``): transform counts, verdicts."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.bench.speed import REFERENCE_SPEED_UM_PER_S, _install, _model, _Recorder, run_speed_bench, verdicts


@pytest.mark.parametrize("scene,kernel,per_step,per_iteration", [
    ("single", "fused", 15, 10), ("chamber", "fused", 15, 10), ("single", "compiled", 15, 10),
    ("chamber", "compiled", 15, 10),
    # plain: the swept phi update transforms phi again (3 transforms), the unswept one 2; a
    # bottom-loaded chamber is swept like one substrate, a symmetric start is not
    ("single", "plain", 14, 15), ("chamber", "plain", 14, 15), ("chamber-symmetric", "plain", 13, 15)])
def test_transforms_per_step_are_as_documented(scene, kernel, per_step, per_iteration):
    name, _, start = scene.partition("-")
    model = _model(name, "standard", kernel, {"chamber_start": start} if start else None)
    state = model.initial_state()
    rec = _Recorder()
    _install(model, rec)
    for _ in range(3):
        rec.calls.clear()
        state, info = model.step(state)
        assert rec.transforms() == per_step + per_iteration * info.stokes_iterations


def _row(case, wall, sim, v, steady=True):
    return {"case": case, "wall_s": wall, "sim_time_s": sim, "wall_s_per_sim_s": wall / sim,
            "steady": steady, "speed_um_per_s": v, "effective_height_um": 4.0, "peak_rss_mb": 100.0}


def _profile(ratio):
    return [{"kernel": "compiled", "preset": "standard", "scene": "single", "grid": "128x64", "step_ms": 2.0,
             "step_over_batched_floor": ratio, "step_over_floor": ratio, "fft_per_step": 25,
             "fft_floor_batched_ms": 2.0 / ratio, "fft_floor_ms": 2.0 / ratio}]


def test_verdicts_need_accuracy_and_speed_and_a_steady_run():
    base = [_row("paper", 20.0, 2.0, float("nan")), _row("paper-plain", 20.0, 2.0, float("nan")),
            _row("standard-window", 2.0, 20.0, 0.18), _row("standard-plain-window", 3.0, 20.0, 0.18)]
    # paper: 10 s per simulated s -> 2160 s for the 216 s of a steady run; 400x needs <= 5.4 s
    ref = REFERENCE_SPEED_UM_PER_S
    fast = pd.DataFrame(base + [_row("standard-steady", 4.0, 100.0, ref * 1.002)])
    lines = verdicts(fast, _profile(2.5))
    assert lines[0].endswith(": met") and "2.50x" in lines[0]
    assert [ln for ln in lines if "standard-steady" in ln][0].endswith(": met")
    slow = pd.DataFrame(base + [_row("standard-steady", 6.0, 100.0, ref * 1.002)])
    assert [ln for ln in verdicts(slow, _profile(3.5)) if "standard-steady" in ln][0].endswith("NOT met")
    assert verdicts(slow, _profile(3.5))[0].endswith("NOT met")
    off = pd.DataFrame(base + [_row("standard-steady", 1.0, 100.0, ref * 1.02)])
    assert [ln for ln in verdicts(off, _profile(2.0)) if "standard-steady" in ln][0].endswith("NOT met")
    unsteady = pd.DataFrame(base + [_row("standard-steady", 1.0, 100.0, ref, steady=False)])
    assert [ln for ln in verdicts(unsteady, _profile(2.0)) if "standard-steady" in ln][0].endswith("NOT met")


def test_the_error_splits_into_the_stopping_rule_the_grid_and_the_references_own_rule():
    from cellwet.bench.speed import REFERENCE_CONVERGED_UM_PER_S, STOKES_CONVERGED_CASE

    conv_ref = REFERENCE_CONVERGED_UM_PER_S
    base = [_row("paper", 20.0, 2.0, float("nan")), _row("standard-steady", 6.0, 216.0, conv_ref * 1.015)]
    conv = {**_row(STOKES_CONVERGED_CASE, 60.0, 206.0, conv_ref * 0.987), "stokes_iterations_per_step": 17.8}
    lines = verdicts(pd.DataFrame(base + [conv]), [])
    (split,) = [ln for ln in lines if ln.startswith("standard-steady's error, split")]
    # 1.015 / 0.987 - 1 = +2.84%; the grid against accurate converged (not the unconverged
    # reference: that would read -1.09%), -1.30%; the reference 0.02997 is 0.21% below 0.030032
    assert "the Stokes stopping rule +2.84%, the grid -1.30% (against accurate converged, 0.030032)" in split
    assert "the reference's own rule +0.21% (0.02997 against it)" in split
    assert "17.8 sweeps per step, 10.0x the wall" in split and split.endswith(
        "NOT within the target's 1% with both solves converged")
    # the converged run is no option for a shorter approach, and has no 400x line of its own
    assert not any(STOKES_CONVERGED_CASE in ln and ("option" in ln or "400x" in ln) for ln in lines)
    near = {**conv, "speed_um_per_s": conv_ref * 0.995}
    (split,) = [ln for ln in verdicts(pd.DataFrame(base + [near]), []) if "split" in ln]
    assert split.endswith(": within the target's 1% with both solves converged")
    # a converged run that did not settle splits nothing
    (split,) = [ln for ln in verdicts(pd.DataFrame(base + [{**conv, "steady": False}]), []) if "split" in ln]
    assert split.endswith(": no split, the converged run is NOT steady") and "grid" not in split


def test_fig2_sweep_verdict_needs_two_minutes_and_every_run_steady():
    def line(wall, steady):
        sweep = {"wall_s": wall, "runs": 4, "jobs": 2, "preset": "standard", "steady": steady,
                 "max_sim_time_s": 305.0}
        return [ln for ln in verdicts(pd.DataFrame([_row("paper", 20.0, 2.0, float("nan"))]), [], sweep)
                if ln.startswith("sweep, Fig. 2")][0]
    assert line(88.0, 4).endswith(": met") and "88 s wall, 4 of 4 steady" in line(88.0, 4)
    assert line(121.0, 4).endswith("NOT met")
    assert line(60.0, 3).endswith("NOT met")


@pytest.mark.slow
def test_quick_speed_suite_writes_its_table_and_verdicts(tmp_path):
    from cellwet.paper.figures import fig2_specs

    res = run_speed_bench(tmp_path / "speed", quick=True, sweep_specs=fig2_specs("draft"))
    assert (tmp_path / "speed" / "speed.md").is_file() and (tmp_path / "speed" / "speed.csv").is_file()
    assert any(ln.startswith("per step, single") for ln in res["targets"])
    assert any(ln.startswith("steady state, standard-steady") for ln in res["targets"])
    assert any(ln.startswith("sweep, Fig. 2 (4 draft runs") for ln in res["targets"])
    assert set(res["frame"].case) >= {"paper", "standard-steady"}
    assert (res["frame"].peak_rss_mb > 0).all()


def test_map_verdict_is_the_fifteen_minute_target():
    from cellwet.bench.speed import map_verdict

    def line(wall):
        return map_verdict({"wall_s": wall, "runs": 64, "jobs": 2, "preset": "standard", "steady": 40,
                            "max_sim_time_s": 300.0})
    assert line(899.0).endswith(": met") and "64 standard runs on 2 processes" in line(899.0)
    assert "40 of 64 steady" in line(899.0)
    assert line(901.0).endswith("NOT met")


def test_map_axes_keep_the_claims_corners_and_the_five_point_map():
    from cellwet.paper.figures import A_MAP, XI_MAP, fig4a_map_specs, map_axes

    assert A_MAP == (10.0, 17.5, 25.0, 32.5, 40.0) and XI_MAP == (1.0, 5.623, 31.623, 177.828, 1000.0)
    a, xi = map_axes(8)
    assert len(a) == len(xi) == 8 and (a[0], a[-1], xi[0], xi[-1]) == (10.0, 40.0, 1.0, 1000.0)
    assert np.all(np.diff(np.log(xi)) == pytest.approx(np.log(10.0) * 3 / 7, rel=1e-3))
    specs = fig4a_map_specs("standard", 8)
    assert len(specs) == 64 and len({s.key() for s in specs}) == 64
    with pytest.raises(CellwetError, match="map points"):
        map_axes(1)


@pytest.mark.slow
def test_quick_map_suite_runs_its_nine_runs(tmp_path):
    from cellwet.bench.speed import run_map_bench
    from cellwet.paper.figures import fig4a_map_specs

    res = run_map_bench(tmp_path / "map", fig4a_map_specs("draft", 3), quick=True)
    assert res["sweep"]["runs"] == 9 and (tmp_path / "map" / "map.md").is_file()
    assert res["targets"][0].startswith("sweep, Fig. 4a map (9 draft runs on 2 processes)")
