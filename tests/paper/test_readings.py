"""Readings as data: ``reproduce --set`` reaches every run and its cache key, the matrix writes one
row per claim and one column per reading, the default reading is the documented one."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.cli import main
from cellwet.paper import readings as RD
from cellwet.paper import reproduce as R
from cellwet.sim.params import PhysicalParams
from cellwet.sim.sweep import spec


def _fake_sweep(calls):
    def fake(specs, cache, *, jobs, scheduler, continuation=False):
        assert continuation is False  # off unless asked for
        calls.append(list(specs))
        out = []
        for s in specs:
            sets = dict(s.sets)
            a = sets.get("adhesion_pN", 20.0)
            eta = sets.get("protrusion_coefficient", 250.0)
            # speed rises with A under eta = 250 and falls under eta = 1000: a claim that flips
            v = 0.1 + (a if eta < 500 else -a) / 1000
            out.append({"speed_um_per_s": v, "effective_height_um": 5.0 - a / 20, "speed_scatter_um_per_s": 1e-4,
                        "steady": True, "error": "", "wall_s": 1.0,
                        "contact_angle_deg": float(np.degrees(np.arccos(a / 20.0 - 1.0))), **dict(s.labels)})
        return out
    return fake


def test_reproduce_set_reaches_every_run_its_cache_key_and_claims_json(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(R, "run_sweep", _fake_sweep(calls))
    res = R.reproduce(["fig2", "fig3"], out=tmp_path / "r", preset="draft",
                      sets={"protrusion_coefficient": 400.0, "band_rule": "max"})
    specs = calls[0]
    assert len(specs) == 4 + 8
    assert all(dict(s.sets)["protrusion_coefficient"] == 400.0 for s in specs)
    assert all(s.resolved().params.protrusion_coefficient == 400.0 for s in specs)
    assert all(s.resolved().params.band_rule == "max" for s in specs)
    # the figure's own keys are kept
    assert sorted(dict(s.sets)["adhesion_pN"] for s in specs[:4]) == [10.0, 20.0, 30.0, 40.0]
    plain = [s for n in ("fig2", "fig3") for s in R.FIGURES[n].specs("draft")]
    assert not ({s.key() for s in specs} & {s.key() for s in plain})
    claims = json.loads((tmp_path / "r" / "claims.json").read_text())
    assert claims and all(c["sets"] == {"protrusion_coefficient": 400.0, "band_rule": "max"} for c in claims)
    assert "`protrusion_coefficient = 400.0`" in (tmp_path / "r" / "claims.md").read_text().splitlines()[0]
    assert json.loads((tmp_path / "r" / "run.json").read_text())["sets"]["band_rule"] == "max"
    assert res["claims"][0]["sets"]["protrusion_coefficient"] == 400.0


def test_reproduce_set_refuses_a_key_the_figure_sweeps(tmp_path):
    with pytest.raises(CellwetError, match=r"--set adhesion_pN: figure fig2 sets adhesion_pN"):
        R.reproduce(["fig2"], out=tmp_path / "r", preset="draft", sets={"adhesion_pN": 25.0})
    assert not (tmp_path / "r").exists()


def test_one_substrate_runs_share_a_cache_key_across_band_rules_chambers_do_not():
    one = [spec("single_substrate", "draft", band_rule=r) for r in ("max", "sum")]
    assert one[0].key() == one[1].key()
    static = [spec("static_wetting", "draft", protrusion_coefficient=e) for e in (250.0, 1000.0)]
    assert static[0].key() == static[1].key()
    ch = [spec("chamber", "draft", band_rule=r) for r in ("max", "sum")]
    assert ch[0].key() != ch[1].key()
    eta = [spec("single_substrate", "draft", protrusion_coefficient=e) for e in (250.0, 1000.0)]
    assert eta[0].key() != eta[1].key()


def test_matrix_has_one_row_per_claim_and_one_column_per_reading(tmp_path, monkeypatch):
    (tmp_path / "m.toml").write_text(
        '[low]\ndescription = "eta 250"\nsets = { protrusion_coefficient = 250.0, band_rule = "sum" }\n'
        '[high]\nsets = { protrusion_coefficient = 1000.0, band_rule = "sum" }\n')
    calls = []
    monkeypatch.setattr(RD, "run_sweep", _fake_sweep(calls))
    res = RD.reproduce_matrix(["fig2", "s3"], matrix=tmp_path / "m.toml", out=tmp_path / "out", preset="draft")
    assert len(calls) == 1  # one sweep for every reading
    wide = pd.read_csv(tmp_path / "out" / "claims_matrix.csv")
    assert list(wide.columns) == ["figure", "id", "claim", "low", "high"]
    assert wide["id"].tolist() == ["fig2-speed-rises", "fig2-heff-falls", "s3-A10", "s3-A20"]
    row = wide.set_index("id").loc["fig2-speed-rises"]
    assert (row["low"], row["high"]) == ("holds", "fails")
    long = pd.read_csv(tmp_path / "out" / "claims_by_reading.csv")
    assert len(long) == 2 * 4 and set(long.reading) == {"low", "high"}
    for name, eta in (("low", 250.0), ("high", 1000.0)):
        cl = json.loads((tmp_path / "out" / "readings" / name / "claims.json").read_text())
        assert {c["sets"]["protrusion_coefficient"] for c in cl} == {eta}
    md = (tmp_path / "out" / "claims_matrix.md").read_text()
    assert "| low | protrusion_coefficient = 250.0, band_rule = sum | 4 of 4 | eta 250 |" in md
    assert (tmp_path / "out" / "claims_matrix.png").stat().st_size > 1000
    assert res["matrix"].shape == (4, 5)


@pytest.mark.parametrize("text, match", [
    ("[a]\nsets = { protrusion_coeff = 1.0 }\n", r"reading 'a': sets.protrusion_coeff: unknown key"),
    ("[a]\nsets = { protrusion_coefficient = -1.0 }\n", r"reading 'a': parameter protrusion_coefficient"),
    ("[a]\nset = { band_rule = 'sum' }\n", r"reading 'a': unknown key 'set'"),
    ('["a b"]\nsets = {}\n', r"a reading's name must be"),
    ("", r"no readings"),
    ("[a\n", r"not valid TOML"),
])
def test_readings_file_errors_name_the_file_the_reading_and_the_key(tmp_path, text, match):
    f = tmp_path / "r.toml"
    f.write_text(text)
    with pytest.raises(CellwetError, match=match) as e:
        RD.read_readings(f)
    assert str(f) in str(e.value)


def test_the_default_reading_is_the_documented_unit_reading():
    p = PhysicalParams()
    assert (p.protrusion_coefficient, p.band_rule) == (250.0, "sum")
    r = RD.read_readings("builtin")
    assert r["unit"]["sets"] == {"protrusion_coefficient": 250.0, "band_rule": "sum"}
    assert r["printed"]["sets"] == {"protrusion_coefficient": 1000.0, "band_rule": "max"}
    scan = sorted(v["sets"]["protrusion_coefficient"] for v in r.values()
                  if v["sets"].get("band_rule") == "sum" and "chamber_start" not in v["sets"])
    assert scan == [100.0, 250.0, 500.0, 750.0, 1000.0]
    lines = Path("docs/parameters.md").read_text().splitlines()
    rows = {ln.split("|")[1].strip(): ln for ln in lines if ln.startswith("| `")}
    assert rows["`protrusion_coefficient`"].rstrip().endswith("| 250 | pN |")
    assert rows["`band_rule`"].rstrip().endswith("| `sum` | |")


def test_cli_refuses_set_with_matrix(tmp_path, capsys):
    rc = main(["reproduce", "fig2", "--matrix", "builtin", "--set", "band_rule=max", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "--set with --matrix" in capsys.readouterr().err


def test_a_bad_set_value_is_refused_before_the_out_folder_is_made(tmp_path):
    with pytest.raises(CellwetError, match=r"--set: figure fig2: parameter protrusion_coefficient"):
        R.reproduce(["fig2"], out=tmp_path / "r", preset="draft", sets={"protrusion_coefficient": -5.0})
    assert not (tmp_path / "r").exists()


def test_a_matrix_reading_that_sets_a_swept_key_is_named(tmp_path):
    (tmp_path / "m.toml").write_text('[mine]\nsets = { adhesion_pN = 25.0 }\n')
    with pytest.raises(CellwetError, match=r"reading 'mine': sets adhesion_pN: figure fig2 sets adhesion_pN"):
        RD.reproduce_matrix(["fig2"], matrix=tmp_path / "m.toml", out=tmp_path / "out", preset="draft")
    assert not (tmp_path / "out").exists()


def test_a_figure_stopped_under_every_reading_keeps_its_row():
    stopped = {"id": "s7-runs", "figure": "s7", "claim": "all runs of the figure finished", "holds": False,
               "evidence": "4 of 4 runs stopped: ..."}
    ok = {"id": "s3-A10", "figure": "s3", "claim": "Young", "holds": True, "evidence": "angle 119 deg"}
    wide, long = RD.claims_matrix({"a": [stopped, ok], "b": [dict(stopped), dict(ok)]})
    assert wide["id"].tolist() == ["s7-runs", "s3-A10"]
    assert wide.set_index("id").loc["s7-runs", "a"] == "fails"
    assert long[long.id == "s7-runs"].evidence.str.startswith("4 of 4 runs stopped").all()


def test_written_readings_read_back_the_same(tmp_path):
    shipped = RD.read_readings("builtin")
    extra = {"odd": {"description": 'quotes " and \\ and µ', "sets": {"protrusion_coefficient": 400.0,
                                                                      "band_rule": "sum", "nx": 96}}}
    path = RD.write_readings({**shipped, **extra}, tmp_path / "r.toml")
    assert RD.read_readings(path) == {**shipped, **extra}
    with pytest.raises(CellwetError, match="finite number"):
        RD.write_readings({"a": {"sets": {"protrusion_coefficient": float("nan")}}}, tmp_path / "x.toml")


def test_the_matrix_bench_times_the_five_readings_and_gives_a_verdict(tmp_path, monkeypatch, capsys):
    from cellwet.bench.speed import MATRIX_READINGS

    calls = []
    monkeypatch.setattr(RD, "run_sweep", _fake_sweep(calls))
    assert main(["bench", "--suite", "matrix", "--quick", "--jobs", "1", "--out", str(tmp_path / "b")]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    # S3's two static caps are one run each under every reading (the cache key leaves out eta_a and the bands)
    assert line.startswith("readings matrix (5 readings, 2 distinct runs, 1 processes, fresh cache)")
    assert "unit 2 of 2" in line and "measures nothing" in line
    assert list(RD.read_readings(tmp_path / "b" / "readings.toml")) == list(MATRIX_READINGS)
    assert len(calls) == 1 and {s.preset for s in calls[0]} == {"draft"}
    wide = pd.read_csv(tmp_path / "b" / "matrix" / "claims_matrix.csv")
    assert list(wide.columns)[3:] == list(MATRIX_READINGS)
    assert "readings matrix" in (tmp_path / "b" / "matrix.md").read_text()


def test_the_matrix_verdict_is_against_twenty_minutes():
    from cellwet.bench.speed import matrix_verdict

    held = {"unit": 22, "printed": 16}
    assert matrix_verdict(611.0, readings=held, claims=26, runs=217, jobs=2, quick=False).endswith("met")
    assert matrix_verdict(1201.0, readings=held, claims=26, runs=217, jobs=2, quick=False).endswith("NOT met")


def _two_matrices(tmp_path):
    """two.toml (readings low and high) and one.toml (low alone) in tmp_path."""
    (tmp_path / "two.toml").write_text('[low]\nsets = { protrusion_coefficient = 250.0 }\n'
                                       '[high]\nsets = { protrusion_coefficient = 1000.0 }\n')
    (tmp_path / "one.toml").write_text('[low]\nsets = { protrusion_coefficient = 250.0 }\n')


def test_a_rerun_with_another_matrix_removes_the_readings_cellwet_wrote_for_the_first(tmp_path, monkeypatch,
                                                                                      capsys):
    _two_matrices(tmp_path)
    calls = []
    monkeypatch.setattr(RD, "run_sweep", _fake_sweep(calls))
    out = tmp_path / "out"

    def run(matrix):
        capsys.readouterr()
        rc = main(["reproduce", "s3", "--preset", "draft", "--matrix", str(tmp_path / matrix), "--out", str(out)])
        return rc, capsys.readouterr()

    assert run("two.toml")[0] == 0
    assert sorted(p.name for p in (out / "readings").iterdir()) == ["high", "low"]
    rc, printed = run("one.toml")
    assert rc == 0
    assert sorted(p.name for p in (out / "readings").iterdir()) == ["low"]
    lines = [ln for ln in printed.out.splitlines() if ln.startswith("removed")]
    assert lines == [f"removed 1 reading folder(s) an earlier run wrote for readings not in this matrix: "
                     f"{out}/readings/high"]
    assert list(pd.read_csv(out / "claims_matrix.csv").columns) == ["figure", "id", "claim", "low"]
    # a folder there that cellwet did not write, or a reading folder holding a user's file too, is
    # refused before any run, and kept
    assert run("two.toml")[0] == 0
    (out / "readings" / "high" / "notes.txt").write_text("mine\n")
    (out / "readings" / "mine").mkdir()
    n_sweeps = len(calls)
    rc, printed = run("one.toml")
    err = printed.err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert f"output {out / 'readings' / 'high'}: not a reading of --matrix {tmp_path / 'one.toml'}" in err[0]
    assert len(calls) == n_sweeps
    assert (out / "readings" / "high" / "notes.txt").read_text() == "mine\n" and (out / "readings" / "mine").is_dir()


@pytest.mark.parametrize("make", ["folder-at-a-listed-name", "another-commands-output", "link"])
def test_a_stale_reading_folder_is_removed_only_if_it_is_a_matrix_readings_own(make, tmp_path, monkeypatch, capsys):
    """A user's folder where the record lists a file, another command's output folder (its record
    lists all it holds, but it is no matrix reading's), or a link, under readings/: refused, kept."""
    _two_matrices(tmp_path)
    calls = []
    monkeypatch.setattr(RD, "run_sweep", _fake_sweep(calls))
    out = tmp_path / "out"
    argv = ["reproduce", "s3", "--preset", "draft", "--out", str(out), "--matrix"]
    assert main([*argv, str(tmp_path / "two.toml")]) == 0
    high = out / "readings" / "high"
    if make == "folder-at-a-listed-name":
        (high / "s3.png").unlink()
        (high / "s3.png").mkdir()
        (high / "s3.png" / "mine.txt").write_text("mine\n")
        keep = high / "s3.png" / "mine.txt"
    elif make == "another-commands-output":
        other = out / "readings" / "sim"
        other.mkdir()
        (other / "summary.json").write_text("{}\n")
        (other / ".cellwet-out.json").write_text(json.dumps(
            {"command": "simulate", "files": ["summary.json"], "cellwet_version": "0.1.0"}))
        keep = other / "summary.json"
    else:
        elsewhere = tmp_path / "elsewhere"
        shutil.copytree(high, elsewhere)
        (out / "readings" / "linked").symlink_to(elsewhere, target_is_directory=True)
        keep = elsewhere / "s3.csv"
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "one.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a reading folder holding only what cellwet wrote there" in err[0], err
    assert keep.exists() and len(calls) == 1


def test_a_file_added_to_a_stale_reading_during_the_run_keeps_its_folder(tmp_path, monkeypatch, capsys):
    _two_matrices(tmp_path)
    calls = []
    fake = _fake_sweep(calls)
    out = tmp_path / "out"

    def adding(specs, cache, *, jobs, scheduler, continuation=False):  # the user writes into the stale folder meanwhile
        if len(calls) == 1:
            (out / "readings" / "high" / "notes.txt").write_text("mine\n")
        return fake(specs, cache, jobs=jobs, scheduler=scheduler, continuation=continuation)

    monkeypatch.setattr(RD, "run_sweep", adding)
    argv = ["reproduce", "s3", "--preset", "draft", "--out", str(out), "--matrix"]
    assert main([*argv, str(tmp_path / "two.toml")]) == 0
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "one.toml")]) == 0
    printed = capsys.readouterr().out
    assert (out / "readings" / "high" / "notes.txt").read_text() == "mine\n"
    assert f"kept {out}/readings/high (a reading not in this matrix)" in printed
    assert "removed" not in printed


@pytest.mark.parametrize("name, kind", [("readings", "folder"), ("readings/low/s3.csv", "file")])
def test_a_matrix_output_entry_of_the_other_kind_is_refused_up_front(name, kind, tmp_path, monkeypatch, capsys):
    (tmp_path / "m.toml").write_text('[low]\nsets = { protrusion_coefficient = 250.0 }\n')
    calls = []
    monkeypatch.setattr(RD, "run_sweep", _fake_sweep(calls))
    out = tmp_path / "out"
    argv = ["reproduce", "s3", "--preset", "draft", "--matrix", str(tmp_path / "m.toml"), "--out", str(out)]
    assert main(argv) == 0
    entry = out / name
    shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    entry.write_text("mine\n") if kind == "folder" else entry.mkdir()
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"output {entry}: exists and is not a {kind}" in err[0], err
    assert len(calls) == 1 and (entry.read_text() == "mine\n" if kind == "folder" else entry.is_dir())
