"""FIT.toml refusals: one CellwetError line naming the file and the key."""

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.fit import fit, parse_fit_config, read_fit_config
from cellwet.fit.forward import analytic_forward

GOOD = """preset = "standard"
observables = ["vx_um_per_s"]
[free]
"adhesion_pN[PDMS]" = {min = 10.0, max = 50.0}
"adhesion_pN[PEG]" = {min = 2.0, max = 30.0}
adhesion_top_pN = {min = 10.0, max = 50.0, prior = "normal", mean = 30.0, sd = 10.0}
[fixed]
max_time_s = 300.0
"""


def _write(tmp_path, text):
    p = tmp_path / "FIT.toml"
    p.write_text(text)
    return p


def test_a_good_config_is_read(tmp_path):
    cfg = read_fit_config(_write(tmp_path, GOOD))
    assert cfg.names == ("adhesion_pN[PDMS]", "adhesion_pN[PEG]", "adhesion_top_pN")
    assert cfg.free[0].coating == "PDMS" and cfg.free[2].prior == "normal"
    assert cfg.fixed == {"max_time_s": 300.0}
    assert cfg.model_relative_error == 0.03 and "MODEL_RELATIVE_ERROR" in cfg.model_relative_error_source
    assert len(cfg.sha256) == 64


@pytest.mark.parametrize("text, key", [
    (GOOD + "colour = 3\n", "colour"),  # lands in [fixed]: an unknown scene key
    ("colour = 3\n" + GOOD, "'colour'"),
    (GOOD + "[sampler]\nn_stepz = 10\n", "sampler.n_stepz"),
    (GOOD + "[likelihood]\nform = \"cauchy\"\n", "likelihood.form"),
    (GOOD.replace('prior = "normal", ', 'prior = "normal", wobble = 1, '), "free.adhesion_top_pN.wobble"),
    (GOOD.replace('"adhesion_pN[PDMS]" = {min = 10.0, max = 50.0}', 'stiffness = {min = 1.0, max = 5.0}'),
     "free.stiffness"),
    (GOOD.replace("min = 10.0, max = 50.0}", "min = 50.0, max = 10.0}", 1), "free.adhesion_pN[PDMS]: bounds"),
    (GOOD.replace("min = 2.0, max = 30.0", "min = 2.0"), "free.adhesion_pN[PEG].max missing"),
    (GOOD.replace("sd = 10.0", "sd = -1.0"), "free.adhesion_top_pN.sd"),
    (GOOD.replace('observables = ["vx_um_per_s"]\n', ""), "observables missing"),
    (GOOD.replace('["vx_um_per_s"]', '["effective_height_um"]'), "H_eff is not measured"),
    (GOOD.replace('["vx_um_per_s"]', '["vz"]'), "unknown observable 'vz'"),
    (GOOD.replace('preset = "standard"', 'preset = "fast"'), "preset = 'fast'"),
    # draft's chamber speeds are -7% to +149% off standard's at this reading: no default model error
    (GOOD.replace('preset = "standard"', 'preset = "draft"'), "likelihood.model_relative_error missing: preset "
                                                             "'draft'"),
    (GOOD.replace("max_time_s = 300.0", "chamber_height_um = 5.0"), "fixed.chamber_height_um"),
    (GOOD.replace("adhesion_top_pN = {min = 10.0, max = 50.0, prior = \"normal\", mean = 30.0, sd = 10.0}\n", ""),
     "adhesion_top_pN missing"),
])
def test_config_errors_name_the_file_and_the_key(tmp_path, text, key):
    p = _write(tmp_path, text)
    with pytest.raises(CellwetError) as e:
        read_fit_config(p)
    msg = str(e.value)
    assert str(p) in msg and key in msg and "\n" not in msg


def test_the_data_must_have_every_observable_and_coating(analysis_dir, fit_doc):
    doc = fit_doc
    import pandas as pd

    cells = pd.read_csv(analysis_dir / "cells.csv")
    cells["area_ratio_bottom_over_top"] = np.nan
    cells.to_csv(analysis_dir / "cells.csv", index=False)
    with pytest.raises(CellwetError, match=r"FIT.toml: observables: contact_ratio_bottom_over_top needs "
                                           r"area_ratio_bottom_over_top"):
        fit(analysis_dir, parse_fit_config(doc), forward=analytic_forward())
    doc["observables"] = ["vx_um_per_s"]
    del doc["free"]["adhesion_pN[PEG]"]
    with pytest.raises(CellwetError, match=r"FIT.toml: adhesion_pN\[PEG\] missing; the data has a PEG bottom"):
        fit(analysis_dir, parse_fit_config(doc), forward=analytic_forward())
    doc["free"]["adhesion_pN[PEG]"] = {"min": 2.0, "max": 30.0}
    doc["fixed"] = {"adhesion_pN[glass]": 20.0}
    with pytest.raises(CellwetError, match=r"fixed.adhesion_pN\[glass\]: no glass bottom in the data"):
        fit(analysis_dir, parse_fit_config(doc), forward=analytic_forward())


def test_the_bench_configs_are_valid():
    from cellwet.bench.fit import bench_config

    full, quick = parse_fit_config(bench_config()), parse_fit_config(bench_config(quick=True))
    assert full.preset == "standard" and full.model_relative_error == 0.03 and full.n_design == 8
    assert quick.preset == "draft" and quick.model_relative_error == 0.5 and quick.n_design == 4
