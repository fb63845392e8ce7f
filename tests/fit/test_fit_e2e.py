"""One small fit on real `draft` chamber runs (opt-in: -m e2e; 2 design points... a few minutes)."""

import numpy as np
import pytest

from cellwet.fit import parse_fit_config
from cellwet.workflows.fit import fit_command


@pytest.mark.e2e
def test_a_small_fit_on_draft_chamber_runs(tmp_path, make_cells):
    from cellwet.fit.forward import SweepForward

    cfg = parse_fit_config({
        "preset": "draft", "observables": ["vx_um_per_s"],
        "free": {"adhesion_pN[PDMS]": {"min": 20.0, "max": 40.0}},
        "fixed": {"adhesion_top_pN": 30.0, "max_time_s": 200.0},
        "likelihood": {"model_relative_error": 0.1},  # draft has no measured chamber error (docs/fit.md)
        "design": {"n_points": 4, "seed": 0}, "sampler": {"n_walkers": 8, "n_steps": 600, "burn": 200}})
    # the data: cells drawn about one draft run's speed at h = 6 um, PDMS 30 pN
    run = SweepForward("draft", tmp_path / "cache", progress=False)(
        [dict(chamber_height_um=6.0, adhesion_pN=30.0, adhesion_top_pN=30.0, max_time_s=200.0)])[0]
    cells = make_cells(np.random.default_rng(0), truth={"adhesion_pN[PDMS]": 30.0, "adhesion_pN[PEG]": 10.0,
                                                       "adhesion_top_pN": 30.0})
    cells = cells[(cells["bottom_coating"] == "PDMS") & (cells["chamber_height_um"] == 5.0)].copy()
    cells["chamber_height_um"] = 6.0
    cells["vx_um_per_s"] *= run["speed_um_per_s"] / cells["vx_um_per_s"].mean()
    (tmp_path / "ana").mkdir()
    cells.to_csv(tmp_path / "ana" / "cells.csv", index=False)
    (tmp_path / "FIT.toml").write_text("")  # the config is passed parsed; the file is the CLI's
    from cellwet.fit import fit

    res = fit(tmp_path / "ana", cfg, cache_dir=tmp_path / "cache")
    assert len(res.design) == 4 and set(res.design["cache_key"].str.len()) == {20}
    assert res.info["surrogates"][0]["n_train"] == int((res.design["status"] == "used").sum())
    s = res.summary.iloc[0]
    assert 20.0 <= s["q2_5"] < s["q97_5"] <= 40.0
    # the same fit through the command's writer reuses the cache (no new run)
    out = fit_command(tmp_path / "ana", config=_write(tmp_path), out=tmp_path / "out", cache=tmp_path / "cache",
                      progress=False)
    assert (tmp_path / "out" / "fit.md").is_file() and out["result"].summary.shape[0] == 1


def _write(tmp_path):
    p = tmp_path / "FIT.toml"
    p.write_text('preset = "draft"\nobservables = ["vx_um_per_s"]\n[free]\n"adhesion_pN[PDMS]" = '
                 '{min = 20.0, max = 40.0}\n[fixed]\nadhesion_top_pN = 30.0\nmax_time_s = 200.0\n'
                 '[likelihood]\nmodel_relative_error = 0.1\n[design]\nn_points = 4\nseed = 0\n'
                 '[sampler]\nn_walkers = 8\nn_steps = 600\nburn = 200\n')
    return p
