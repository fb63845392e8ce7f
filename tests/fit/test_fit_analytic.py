"""The fit on the analytic forward model (no simulation): recovery of a planted truth, the excluded
runs, the output files and their columns, the command line."""

import json

import numpy as np
import pandas as pd
import pytest

from cellwet.cli import main
from cellwet.fit import fit, parse_fit_config
from cellwet.fit.forward import analytic_forward
from cellwet.workflows.fit import fit_command


@pytest.fixture(scope="module")
def recovered(tmp_path_factory):
    import copy

    from conftest import CONFIG, synthetic_cells

    d = tmp_path_factory.mktemp("analysis")
    # one fixed data set; how often the 95% intervals hold the truth over many is the coverage
    # study's (test_coverage.py: 94% over 40 data sets)
    synthetic_cells(np.random.default_rng(1)).to_csv(d / "cells.csv", index=False)
    return fit(d, parse_fit_config(copy.deepcopy(CONFIG)), forward=analytic_forward())


def test_the_planted_truth_is_inside_the_95_percent_intervals(recovered, truth):
    s = recovered.summary.set_index("parameter")
    for name, value in truth.items():
        assert s.loc[name, "q2_5"] < value < s.loc[name, "q97_5"], (name, s.loc[name].to_dict())
        assert s.loc[name, "identification"] == "identified"
    d = recovered.info["diagnostics"]
    assert 0.2 < d["acceptance_fraction_mean"] < 0.8
    assert all(t > 1 for t in d["autocorr_time_steps"]) and min(d["effective_sample_size"]) > 200
    # the surrogate of a smooth model is accurate, and its LOO error is reported
    assert all(s["loo_rmse_relative"] < 0.02 for s in recovered.info["surrogates"])
    # residuals over SEMs of 4 days each: Student t with 3 degrees of freedom, heavy-tailed
    r = np.abs(recovered.predictive["standardised_residual"])
    assert np.median(r) < 1.5 and (r < 6).all()


def test_runs_that_are_not_steady_or_failed_are_shown_and_excluded(analysis_dir, fit_doc):
    base = analytic_forward()

    def forward(points):
        out = base(points)
        for p, r in zip(points, out):
            if p["adhesion_pN"] > 45:
                r.update(steady=False, stop_reason="time limit max_time_s = 300 s reached before steady state")
            if p["adhesion_top_pN"] > 48:
                r.update(error="blow-up", steady=False)
        return out

    fit_doc["sampler"]["n_steps"] = 400
    fit_doc["sampler"]["burn"] = 100
    res = fit(analysis_dir, parse_fit_config(fit_doc), forward=forward)
    st = res.design["status"]
    assert st.str.startswith("not steady: time limit").any() and st.str.startswith("failed: blow-up").any()
    used = res.design[st == "used"]
    assert (used["adhesion_top_pN"] <= 48).all() and not (
        (used["bottom_coating"] == "PDMS") & (used["adhesion_pN[PDMS]"] > 45)).any()
    n_used = {(s["chamber_height_um"], s["bottom_coating"]): s["n_train"] for s in res.info["surrogates"]}
    for (h, c), n in n_used.items():
        assert n == ((res.design["chamber_height_um"] == h) & (res.design["bottom_coating"] == c)
                     & (st == "used")).sum()
    assert res.info["design"]["n_runs_excluded"] == int((st != "used").sum()) > 0


POSTERIOR_COLUMNS = ["adhesion_pN[PDMS]", "adhesion_pN[PEG]", "adhesion_top_pN", "log_posterior", "walker", "step"]
SUMMARY_COLUMNS = ["parameter", "median", "q2_5", "q97_5", "mean", "sd", "prior", "min", "max", "prior_q2_5",
                   "prior_q97_5", "width_ratio_posterior_over_prior", "identification", "autocorr_time_steps",
                   "effective_sample_size"]


def test_the_outputs_and_their_columns(analysis_dir, fit_doc, tmp_path):
    import tomllib  # noqa: F401  (the config is written as TOML below)

    fit_doc["sampler"].update(n_steps=400, burn=100)
    fit_doc["design"]["refine_points"] = 6
    cfg = tmp_path / "FIT.toml"
    cfg.write_text(_toml(fit_doc))
    out = tmp_path / "out"
    res = fit_command(analysis_dir, config=cfg, out=out, forward=analytic_forward(), progress=False)
    names = {p.name for p in out.iterdir()}
    assert {"posterior.csv", "summary.csv", "design.csv", "data.csv", "predictive.csv", "fit.json", "corner.png",
            "predictive.png", "fit.md"} <= names
    post = pd.read_csv(out / "posterior.csv")
    assert list(post.columns) == POSTERIOR_COLUMNS and len(post) == 24 * 300
    assert list(pd.read_csv(out / "summary.csv").columns) == SUMMARY_COLUMNS
    design = pd.read_csv(out / "design.csv")
    assert set(design["batch"]) == {0, 1} and len(design) == (30 + 6) * 4
    assert {"status", "speed_um_per_s", "contact_ratio_bottom_over_top", "cache_key"} <= set(design.columns)
    pred = pd.read_csv(out / "predictive.csv")
    assert {"data_mean", "data_sem", "model_q2_5", "model_q97_5", "standardised_residual",
            "surrogate_loo_rmse", "day_values"} <= set(pred.columns) and len(pred) == 8
    j = json.loads((out / "fit.json").read_text())
    assert set(j["parameters"]) == set(POSTERIOR_COLUMNS[:3])
    assert {"median", "q2_5", "q97_5"} <= set(j["parameters"]["adhesion_top_pN"])
    assert j["design"]["n_points"] == 36 and j["design"]["refinement"] == "done"
    assert {"acceptance_fraction_mean", "autocorr_time_steps", "effective_sample_size"} <= set(j["diagnostics"])
    assert all("loo_rmse" in s for s in j["surrogates"])
    prov = j["provenance"]
    assert prov["cellwet_version"] and prov["libraries"]["emcee"] and prov["inputs"]["cells_csv_sha256"]
    assert j["likelihood"]["model_relative_error"] == 0.0
    md = (out / "fit.md").read_text()
    assert "identified" in md and "standardised residual" in md and "Correlations" in md
    assert res["result"].summary.shape[0] == 3


def _toml(doc: dict) -> str:
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + "}"
        return repr(v)

    lines = [f"{k} = {val(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, t in doc.items():
        if isinstance(t, dict):
            lines.append(f"[{k}]")
            lines += [f"{json.dumps(n)} = {val(v)}" for n, v in t.items()]
    return "\n".join(lines) + "\n"


def test_the_command_line(analysis_dir, fit_doc, tmp_path, monkeypatch, capsys):
    import cellwet.fit.forward as fw

    fit_doc["sampler"].update(n_steps=300, burn=100)
    cfg = tmp_path / "FIT.toml"
    cfg.write_text(_toml(fit_doc))
    monkeypatch.setattr(fw, "SweepForward", lambda *a, **k: analytic_forward())
    out = tmp_path / "o"
    assert main(["fit", str(analysis_dir), "--config", str(cfg), "--out", str(out), "-q"]) == 0
    text = capsys.readouterr().out
    assert "adhesion_pN[PDMS]:" in text and "fit.md" in text and (out / "fit.json").is_file()
    assert main(["fit", str(analysis_dir), "--config", str(cfg), "--out", str(out)]) == 2  # not empty
    assert "not empty" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(_toml(fit_doc).replace("[free]", "[free]\nfoo = {min = 1.0, max = 2.0}"))
    assert main(["fit", str(analysis_dir), "--config", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err and "free.foo" in err
