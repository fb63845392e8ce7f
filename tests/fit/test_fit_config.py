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


def _refused(tmp_path, text, *words):
    p = _write(tmp_path, text)
    with pytest.raises(CellwetError) as e:
        read_fit_config(p)
    msg = str(e.value)
    assert str(p) in msg and "\n" not in msg and all(w in msg for w in words), msg
    return msg


FIXED_PEG = GOOD.replace('"adhesion_pN[PEG]" = {min = 2.0, max = 30.0}\n', "")


@pytest.mark.parametrize("value", ['"x"', "nan", "true", "-1.0"])
def test_a_fixed_coating_adhesion_that_is_not_a_number_is_refused(tmp_path, value):
    _refused(tmp_path, FIXED_PEG + f'"adhesion_pN[PEG]" = {value}\n', "fixed.adhesion_pN[PEG]",
             "expected a finite number >= 0")
    assert read_fit_config(_write(tmp_path, FIXED_PEG + '"adhesion_pN[PEG]" = 5\n')).fixed["adhesion_pN[PEG]"] == 5.0


@pytest.mark.parametrize("value", ['"abc"', "true", "nan", "-30.0"])
def test_a_fixed_scene_value_the_model_refuses_is_refused_when_read(tmp_path, value):
    text = GOOD.replace('adhesion_top_pN = {min = 10.0, max = 50.0, prior = "normal", mean = 30.0, sd = 10.0}\n', "")
    _refused(tmp_path, text + f"adhesion_top_pN = {value}\n", "fixed.adhesion_top_pN", "expected a number >= 0")
    _refused(tmp_path, GOOD.replace("max_time_s = 300.0", "max_time_s = -5"), "fixed.max_time_s",
             "expected a positive number")


@pytest.mark.parametrize("obs", ['[["vx"]]', "[1]", '["vx", ["speed"]]'])
def test_observables_that_are_not_a_list_of_strings_are_refused(tmp_path, obs):
    _refused(tmp_path, GOOD.replace('["vx_um_per_s"]', obs), "observables =", "list of names (strings)")


def test_a_normal_prior_with_no_mass_within_its_bounds_is_refused(tmp_path):
    far = GOOD.replace("mean = 30.0, sd = 10.0", "mean = 1e6, sd = 0.001")
    _refused(tmp_path, far, "free.adhesion_top_pN", "normal prior", "mass within the bounds [10, 50]")
    # a mean outside the bounds with mass inside them is a legitimate truncated prior
    cfg = read_fit_config(_write(tmp_path, GOOD.replace("mean = 30.0, sd = 10.0", "mean = 60.0, sd = 10.0")))
    assert cfg.free[2].mean == 60.0


@pytest.mark.parametrize("key, n", [("n_points", 1000000000000), ("n_points", 10001), ("refine_points", 10**9)])
def test_a_design_of_more_than_10000_points_is_refused(tmp_path, key, n):
    _refused(tmp_path, GOOD + f"[design]\n{key} = {n}\n", f"design.{key} = {n}", "<= 10000")
    assert read_fit_config(_write(tmp_path, GOOD + "[design]\nn_points = 10000\n")).n_design == 10000


@pytest.mark.parametrize("name, bounds, words", [
    ('"adhesion_pN[PEG]"', "min = -40.0, max = -4.0", ["free.adhesion_pN[PEG]: at its min -40",
                                                        "adhesion_pN: expected a number >= 0"]),
    ("adhesion_top_pN", "min = -10.0, max = 50.0", ["free.adhesion_top_pN: at its min -10"]),
    ("polarity", "min = -1.0, max = 1.0", ["free.polarity: at its midpoint 0", "expected +1 or -1"]),
])
def test_free_bounds_the_model_refuses_are_refused_when_read(tmp_path, name, bounds, words):
    text = GOOD.replace('"adhesion_pN[PEG]" = {min = 2.0, max = 30.0}', f"{name} = {{{bounds}}}") \
        if name == '"adhesion_pN[PEG]"' else GOOD.replace("[fixed]", f"{name} = {{{bounds}}}\n[fixed]")
    if name == "adhesion_top_pN":
        text = text.replace('adhesion_top_pN = {min = 10.0, max = 50.0, prior = "normal", mean = 30.0, sd = 10.0}\n',
                            "")
    _refused(tmp_path, text, *words, "valid range")


def _cells_with(analysis_dir, edit):
    import pandas as pd

    cells = pd.read_csv(analysis_dir / "cells.csv")
    edit(cells)
    cells.to_csv(analysis_dir / "cells.csv", index=False)


@pytest.mark.parametrize("col", ["bottom_coating", "chamber_height_um", "day"])
def test_cells_without_a_coating_height_or_day_are_refused_not_dropped(analysis_dir, fit_doc, col):
    def edit(cells):
        cells.loc[[3, 40, 41], col] = np.nan

    _cells_with(analysis_dir, edit)
    with pytest.raises(CellwetError) as e:
        fit(analysis_dir, parse_fit_config(fit_doc), forward=analytic_forward())
    msg = str(e.value)
    assert str(analysis_dir / "cells.csv") in msg and f"column {col}: 3 row(s) without a value" in msg, msg


@pytest.mark.parametrize("col, value, what", [
    ("vx_um_per_s", np.inf, "not finite"), ("vx_um_per_s", -np.inf, "not finite"),
    ("area_ratio_bottom_over_top", -1.0, "negative or not finite"),
    ("area_ratio_bottom_over_top", np.inf, "negative or not finite"),
    ("chamber_height_um", 0.0, "not a positive finite height"),
])
def test_impossible_speeds_ratios_and_heights_in_cells_csv_are_refused(analysis_dir, fit_doc, col, value, what):
    def edit(cells):
        cells.loc[[5, 6], col] = value

    _cells_with(analysis_dir, edit)
    fit_doc["sampler"].update(n_steps=100, burn=10)
    with pytest.raises(CellwetError) as e:
        fit(analysis_dir, parse_fit_config(fit_doc), forward=analytic_forward())
    msg = str(e.value)
    assert str(analysis_dir / "cells.csv") in msg and f"column {col}: 2 row(s) {what}" in msg, msg


def test_empty_speeds_and_zero_or_empty_ratios_are_kept(analysis_dir):
    from cellwet.fit.likelihood import read_cells

    def edit(cells):  # a DIC cell has no ratio, a confocal one no speed; 0: no bottom contact
        cells.loc[0, "area_ratio_bottom_over_top"] = 0.0

    _cells_with(analysis_dir, edit)
    cells = read_cells(analysis_dir, ["vx_um_per_s", "contact_ratio_bottom_over_top"])
    assert cells["area_ratio_bottom_over_top"].iloc[0] == 0.0
    assert cells["vx_um_per_s"].isna().any() and cells["area_ratio_bottom_over_top"].isna().any()


def test_a_column_named_twice_in_cells_csv_is_refused(analysis_dir, fit_doc, tmp_path, monkeypatch, capsys):
    import cellwet.fit.forward as fw
    from cellwet.cli import main
    from test_fit_analytic import _toml

    f = analysis_dir / "cells.csv"
    lines = f.read_text().splitlines()
    # a cell id column misnamed: pandas would read the ids as vx_um_per_s, the speeds as vx_um_per_s.1
    f.write_text("\n".join(["vx_um_per_s," + lines[0]] + [f"{i}," + x for i, x in enumerate(lines[1:])]) + "\n")
    cfg = tmp_path / "FIT.toml"
    fit_doc["sampler"].update(n_steps=100, burn=10)
    cfg.write_text(_toml(fit_doc))
    monkeypatch.setattr(fw, "SweepForward", lambda *a, **k: analytic_forward())
    assert main(["fit", str(analysis_dir), "--config", str(cfg), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(f) in err and "'vx_um_per_s' appears twice in the header" in err, err


def test_fixed_values_valid_only_together_are_taken(tmp_path):
    # frame_velocity_um_per_s is valid only beside frame = "constant": checked alone it was refused
    from cellwet.fit.config import parse_fit_config

    doc = {"observables": ["vx"], "free": {"adhesion_pN[PEG]": {"min": 4.0, "max": 30.0}},
           "fixed": {"adhesion_pN[PDMS]": 30.0, "adhesion_top_pN": 30.0, "frame": "constant",
                     "frame_velocity_um_per_s": 0.1}}
    cfg = parse_fit_config(doc)
    assert cfg.fixed["frame"] == "constant" and cfg.fixed["frame_velocity_um_per_s"] == 0.1
