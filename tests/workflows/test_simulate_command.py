"""`cellwet simulate`: the files DESIGN promises, a stopped run's diagnosis, one-line refusals."""

import json

import numpy as np
import pytest


def test_simulate_cli_writes_the_promised_outputs(tmp_path, capsys):
    from cellwet.cli import main

    out = tmp_path / "run"
    rc = main(["simulate", "single_substrate", "--preset", "draft", "--set", "max_time_s=4",
               "--quiet", "--out", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("speed_um_per_s", "effective_height_um", "cell_length_um", "area_um2",
                "contact_length_bottom_um", "contact_length_top_um", "contact_angle_deg", "steady",
                "sim_time_s", "steps", "wall_s", "preset", "params", "numerics", "cellwet_version"):
        assert key in s
    assert s["contact_length_top_um"] is None and s["contact_angle_deg"] is None
    head = (out / "timeseries.csv").read_text().splitlines()[0]
    assert head.startswith("t_s,x_c_um,speed_um_per_s,area_um2,effective_height_um")
    assert (out / "fields.npz").exists() and (out / "shape.png").exists()
    # refuses to clobber, one line, non-zero
    rc = main(["simulate", "single_substrate", "--preset", "draft", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--force" in err[0]


def test_stopped_simulation_is_one_line_and_leaves_its_state(tmp_path, capsys):
    """A run past the advective CFL limit stops at its first step with one line naming the limit
    and what it wrote for diagnosis; there is no summary to mistake for a result. (dt_s = 0.8 s:
    CFL 1.01 at step 1 under the default eta_a = 250 pN; 0.2 s, which stopped the 1000 pN cell at
    step 1, passes the guard for three steps.)"""
    from cellwet.cli import main

    out = tmp_path / "run"
    rc = main(["simulate", "single_substrate", "--set", "dt_s=0.8", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "CFL" in err[0] and "fields_at_stop.npz" in err[0]
    assert not (out / "summary.json").exists()
    with np.load(out / "fields_at_stop.npz") as z:
        assert z["phi"].shape == (64, 128) and float(z["t_s"]) == pytest.approx(0.8)
    assert (out / "timeseries.csv").read_text().startswith("t_s,")


def test_cli_bad_parameter_is_one_line(capsys, tmp_path):
    from cellwet.cli import main

    rc = main(["simulate", "single_substrate", "--set", "viscosity_pN_s_per_um=-3", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "viscosity_pN_s_per_um" in err[0]
    assert not (tmp_path / "x").exists()
