"""`cellwet reproduce --continuation`: the choice is recorded in run.json, each run's start in
timings.csv (a cold sweep's table keeps its columns), and it is refused with --scheduler before any
folder is made."""

import json

import pandas as pd
import pytest

from cellwet.cli import main


def test_continuation_is_recorded_per_run_and_a_cold_sweep_keeps_its_columns(tmp_path):
    # 0.05 s: both runs of Fig. S3 stop at their time limit, so the second has no steady parent to
    # start from and starts from the initial shape
    args = ["reproduce", "s3", "--preset", "draft", "--set", "max_time_s=0.05"]
    assert main([*args, "--continuation", "--out", str(tmp_path / "c")]) == 0
    t = pd.read_csv(tmp_path / "c" / "timings.csv")
    assert t["started_from"].tolist() == ["cold", "cold"] and (t["sim_time_s"] > 0).all()
    assert json.loads((tmp_path / "c" / "run.json").read_text())["continuation"] is True
    cold_columns = ["figure", "adhesion_pN", "wall_s"]
    assert main([*args, "--out", str(tmp_path / "o")]) == 0
    assert pd.read_csv(tmp_path / "o" / "timings.csv").columns.tolist() == cold_columns
    assert json.loads((tmp_path / "o" / "run.json").read_text())["continuation"] is False
    # the columns follow the command, not the cache: a cold resume of the continued folder keeps a
    # cold table; a continued resume of the cold folder says its cached runs started cold
    assert main([*args, "--out", str(tmp_path / "c")]) == 0
    assert pd.read_csv(tmp_path / "c" / "timings.csv").columns.tolist() == cold_columns
    assert main([*args, "--continuation", "--out", str(tmp_path / "o")]) == 0
    assert pd.read_csv(tmp_path / "o" / "timings.csv")["started_from"].tolist() == ["cold", "cold"]


@pytest.mark.parametrize("matrix", [False, True])
def test_continuation_with_a_scheduler_is_one_line_and_exit_2_before_any_folder(matrix, tmp_path, capsys):
    (tmp_path / "m.toml").write_text("[a]\nsets = { protrusion_coefficient = 250.0 }\n")
    more = ["--matrix", str(tmp_path / "m.toml")] if matrix else []
    out = tmp_path / "o"
    assert main(["reproduce", "s3", "--preset", "draft", *more, "--continuation", "--scheduler",
                 "tcp://127.0.0.1:8786", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--continuation with --scheduler" in err[0], err
    assert not out.exists()
