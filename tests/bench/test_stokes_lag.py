"""``cellwet bench --suite stokes``: the Stokes stopping rule against the converged iteration."""

import pandas as pd
import pytest

from cellwet.bench.stokes_lag import COLUMNS, POINTS, lag_verdicts, placement_cases, stokes_cases
from cellwet.cli import main


def _row(point, case, v, *, its=1.0, wall=1.0, steady=True):
    return {"point": point, "case": case, "scene": "single", "speed_um_per_s": v, "effective_height_um": 5.0,
            "sim_time_s": 200.0, "wall_s": wall, "stokes_iterations_per_step": its, "steady": steady}


def test_a_lag_beyond_the_steady_tolerance_is_not_within_and_one_inside_it_is():
    df = pd.DataFrame([_row("far", "default", 0.0304), _row("far", "converged", 0.02965, its=18.0, wall=7.0),
                       _row("near", "default", 0.03001), _row("near", "converged", 0.03000)],
                      columns=list(COLUMNS))
    far, near = lag_verdicts(df, steady_tol=2e-3)
    assert "speed +2.53%" in far and "7.0x the wall" in far and far.endswith("NOT within the steady tolerance (0.2%)")
    assert "speed +0.03%" in near and near.endswith(": within the steady tolerance (0.2%)")


def test_the_fixed_placements_mean_is_reported_beside_both():
    rows = [_row("p", "default", 0.0304), _row("p", "converged", 0.0296)]
    rows += [_row("p", f"fixed at {k}/4 row", v, steady=k < 3) for k, v in enumerate((0.031, 0.029, 0.028, 0.030))]
    (line,) = lag_verdicts(pd.DataFrame(rows, columns=list(COLUMNS)), steady_tol=2e-3)
    # mean 0.0295: the default +3.05%, the converged +0.34%, 3 of 4 fixed placements steady
    assert "mean 0.029500 um/s (default +3.05%, converged +0.34%, 3 of 4 steady)" in line


def test_the_cases_cover_every_point_both_ways_and_the_placements_span_one_row():
    cases = stokes_cases(quick=False)
    assert len(cases) == 2 * len(POINTS)
    conv = [c for c in cases if c[1] == "converged"]
    assert all(c[3]["stokes_tol"] == 1e-4 and c[3]["stokes_max_iter"] == 200 for c in conv)
    assert all("stokes_tol" not in c[3] and "max_time_s" not in c[3] for c in cases if c[1] == "default")
    offsets = [c[3]["face_offset_um"] for c in placement_cases(0.4, quick=False)]
    assert offsets == [0.0, 0.1, 0.2, 0.30000000000000004]
    assert all(c[3]["face_sweep_period_s"] == 0.0 for c in placement_cases(0.4, quick=True))


@pytest.mark.slow  # 16 processes' runs, about 10 s: beside the quick speed and map suites (docs/testing.md)
def test_the_quick_suite_runs_and_writes_its_table(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["bench", "--suite", "stokes", "--quick", "--jobs", "1", "--out", str(out)]) == 0
    df = pd.read_csv(out / "stokes.csv")
    assert list(df.columns) == list(COLUMNS) and len(df) == 2 * len(POINTS) + 4
    text = (out / "stokes.md").read_text()
    assert text.count("--quick (1 s of model time each, not a measurement)") == len(POINTS)
    printed = capsys.readouterr().out
    assert "--quick (1 s of model time each, not a measurement): Fig. 2, A = 20 pN: default" in printed
