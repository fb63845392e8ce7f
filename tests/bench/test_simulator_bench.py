"""The simulator benchmark's bookkeeping and the stability-at-the-extremes classes."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.bench.extremes import run_case
from cellwet.bench.simulator import add_errors, bench_cases, target_lines
from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams, preset


def _row(case, wall, v, h, lc=10.0):
    return {"scene": "single", "case": case, "wall_s_per_sim_s": wall, "speed_um_per_s": v,
            "effective_height_um": h, "contact_length_bottom_um": lc, "error": ""}


def test_errors_and_ratios_are_against_reference_and_paper():
    df = add_errors(pd.DataFrame([_row("reference", 100.0, 0.20, 4.0), _row("paper", 10.0, 0.21, 4.0),
                                  _row("standard", 0.1, 0.201, 3.98), _row("draft", 0.04, 0.18, 4.0)]))
    s = df.set_index("case")
    assert s.loc["standard", "speed_um_per_s_rel_error"] == pytest.approx(0.005)
    assert s.loc["standard", "effective_height_um_rel_error"] == pytest.approx(0.005)
    assert s.loc["standard", "speedup_vs_paper"] == pytest.approx(100.0)
    assert s.loc["draft", "error_max"] == pytest.approx(0.10)
    lines = target_lines(df)
    assert any("standard" in ln and ": met" in ln for ln in lines)
    assert any("draft" in ln and "NOT met" in ln for ln in lines)  # 250x faster but 10% off


def test_missing_speed_is_not_hidden_in_the_error():
    df = add_errors(pd.DataFrame([_row("reference", 100.0, 0.2, 4.0), _row("standard", 1.0, np.nan, 4.0)]))
    assert np.isnan(df.set_index("case").loc["standard", "error_max"])


def test_bench_has_baseline_reference_and_presets_per_scene():
    for quick in (True, False):
        cases = bench_cases(quick=quick)
        for scene in {c.scene for c in cases}:
            labels = {c.label for c in cases if c.scene == scene}
            assert {"reference", "reference-coarse", "paper", "standard", "draft"} <= labels
    assert {c.scene for c in bench_cases(quick=False)} == {"single", "chamber"}


def test_explicit_scheme_past_its_limit_is_refused_up_front():
    with pytest.raises(CellwetError, match="dt_s .* explicit phase-field limit"):
        CellModel(PhysicalParams(), preset("standard", phase_field_scheme="explicit", dt_s=5e-2))
    CellModel(PhysicalParams(), preset("standard", phase_field_scheme="explicit", dt_s=5e-3))


@pytest.mark.parametrize("scene, sets, outcome, word", [
    ("chamber", {"chamber_height_um": 3.0}, "refused", "chamber_height_um"),
    ("single_substrate", {"viscosity_pN_s_per_um": -1.0}, "refused", "viscosity"),
    ("single_substrate", {"interface_width_um": 0.5}, "refused", "interface_width_um"),
    ("single_substrate", {"dt_s": 0.5}, "stopped", "dt_s"),
    ("single_substrate", {"adhesion_pN": 80.0, "domain_x_um": 40.0}, "stopped", "spread"),
    ("single_substrate", {"adhesion_pN": 20.0}, "ran", ""),
])
def test_each_failure_class_ends_with_its_message(scene, sets, outcome, word):
    r = run_case(scene, sets, preset="draft", max_time_s=20.0)
    assert r["outcome"] == outcome, r
    assert word in r["message"]


def test_continuation_starts_from_the_given_state_and_checks_the_grid():
    from cellwet.sim.results import run_scene
    from cellwet.sim.scene import build_scene

    a = build_scene("single_substrate", preset_name="draft", sets={"adhesion_pN": 30.0, "max_time_s": 4.0})
    _, sa, _, _ = run_scene(a)
    b = build_scene("single_substrate", preset_name="draft", sets={"adhesion_pN": 20.0, "max_time_s": 0.5})
    m, sb, rec, s = run_scene(b, sa)
    assert sb.t_s == pytest.approx(0.5, abs=b.numerics.dt_s) and rec.samples[0].t_s == 0.0
    assert rec.samples[0].cell_length_um == pytest.approx(
        run_scene(build_scene("single_substrate", preset_name="draft",
                              sets={"adhesion_pN": 30.0, "max_time_s": 4.0}))[2].samples[-1].cell_length_um, rel=0.05)
    wrong = build_scene("single_substrate", preset_name="accurate", sets={"max_time_s": 0.1})
    with pytest.raises(CellwetError, match="continuation"):
        run_scene(wrong, sa)


def test_placement_study_moves_the_face_by_fractions_of_a_row(tmp_path):
    from cellwet.bench.simulator import run_placement_study

    res = run_placement_study(tmp_path / "p", presets=("draft",), offsets=2, max_time_s=2.0, jobs=1)
    df = res["frame"]
    dy = preset("draft").dy_um
    assert list(df.offset_rows) == [0.0, 0.5]
    assert df.face_y_um.diff().iloc[1] == pytest.approx(0.5 * dy)
    s = res["summary"].iloc[0]
    assert s.speed_um_per_s_mean_vs_finest_mean == pytest.approx(0.0)  # draft is its own finest here
    assert (tmp_path / "p" / "placement.md").exists()
    assert not (tmp_path / ".p.cellwet.lock").exists()  # released when the study returns
    with pytest.raises(CellwetError, match="--jobs"):
        run_placement_study(tmp_path / "q", presets=("draft",), jobs=0)
    ch = run_placement_study(tmp_path / "c", scene="chamber", presets=("draft",), offsets=1,
                             max_time_s=1.0, jobs=1)["frame"]
    assert ch.scene.iloc[0] == "chamber" and ch.contact_length_bottom_um.iloc[0] > 0


def test_steady_study_takes_variants_and_records_a_stopped_case(tmp_path, monkeypatch):
    from cellwet.bench import simulator as bench

    monkeypatch.setitem(bench.PLACEMENT_VARIANTS, "draft-rows",
                        ("draft", {"ny": 48, "face_refinement": 2.0}))
    monkeypatch.setitem(bench.PLACEMENT_VARIANTS, "draft-dt-1", ("draft", {"dt_s": 1.0}))
    res = bench.run_placement_study(tmp_path / "r", presets=("draft-dt-1", "draft", "draft-rows"),
                                    offsets=1, max_time_s=2.0, jobs=1, title="rows", paper_window_s=0.02)
    df = res["frame"].set_index("preset")
    assert "reduce dt_s" in df.loc["draft-dt-1", "error"]  # recorded, the study went on
    assert np.isnan(df.loc["draft-dt-1", "speed_um_per_s"])
    assert df.loc["draft-rows", "error"] == "" and df.loc["draft-rows", "contact_length_bottom_um"] > 0
    assert res["summary"].iloc[-1].speed_um_per_s_mean_vs_finest_mean == pytest.approx(0.0)
    assert (tmp_path / "r" / "rows.md").exists() and (tmp_path / "r" / "rows.png").exists()
    # paper timed in the same pool: each preset's cost as a multiple, and the targets judged
    sm = res["summary"].set_index("preset")
    assert sm.loc["draft", "x_paper"] > 1.0
    [line] = res["targets"]
    assert line.startswith("draft: steady error") and "against draft-rows" in line
