"""`cellwet synth --from-run`: a one-substrate and a chamber run under the synthetic microscope."""

import json

import pandas as pd
import pytest
import tifffile

from cellwet.cli import main


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    for name, extra in (("one", []), ("chamber", ["--set", "chamber_height_um=10"])):
        scene = "single_substrate" if name == "one" else "chamber"
        assert main(["simulate", scene, "--preset", "draft", "--set", "max_time_s=4", *extra, "--quiet",
                     "--out", str(d / name)]) == 0
    return d


def test_from_run_renders_a_chamber_run(runs, tmp_path, capsys):
    out = tmp_path / "chamber"
    assert main(["synth", "--from-run", str(runs / "chamber"), "--out", str(out), "--seed", "1"]) == 0
    assert "confocal top and bottom" in capsys.readouterr().out
    summary = json.loads((runs / "chamber" / "summary.json").read_text())
    model = json.loads((out / "truth" / "model.json").read_text())["model"]
    assert model["speed_um_per_s"] == pytest.approx(summary["speed_um_per_s"], rel=1e-3)
    assert model["contact_length_top_um"] == pytest.approx(summary["contact_length_top_um"], abs=0.005)
    m = pd.read_csv(out / "manifest.csv")
    assert sorted(m.kind) == ["confocal_bottom", "confocal_top", "dic", "zstack"]
    assert tifffile.imread(out / "images" / "dic.ome.tif").shape[0] == 21
    tracks = pd.read_csv(out / "truth" / "tracks.csv")
    assert tracks.groupby("cell").speed_um_per_s.first().mean() == pytest.approx(model["speed_um_per_s"], rel=1e-9)
    # z-stack slices from the bottom face to the top face, 0.5 um apart
    assert tifffile.imread(out / "images" / "zstack.ome.tif").shape[0] == 21


def test_from_run_one_substrate_has_no_top_contact_image(runs, tmp_path, capsys):
    out = tmp_path / "one"
    assert main(["synth", "--from-run", str(runs / "one"), "--out", str(out)]) == 0
    assert "no confocal_top" in capsys.readouterr().out
    files = sorted(p.name for p in (out / "images").iterdir())
    assert files == ["confocal_bottom.ome.tif", "dic.ome.tif", "zstack.ome.tif"]
    assert not (out / "manifest.csv").exists()


def test_from_run_refuses_a_folder_without_a_run(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["synth", "--from-run", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "summary.json" in err and "cellwet simulate" in err


def test_analyze_reads_the_from_run_manifest(runs, tmp_path):
    """`cellwet analyze` on the manifest `--from-run` writes (one condition, one day): with seed 0
    no DIC cell passes the filters and it raised KeyError 'mean_vx_um_per_s' in the report; now
    conditions.csv keeps the speed columns and the contact ratio, and the report is written."""
    out = tmp_path / "chamber"
    assert main(["synth", "--from-run", str(runs / "chamber"), "--out", str(out), "--seed", "0"]) == 0
    assert main(["analyze", str(out / "manifest.csv"), "--out", str(tmp_path / "an")]) == 0
    c = pd.read_csv(tmp_path / "an" / "conditions.csv")
    assert len(c) == 1 and "mean_vx_um_per_s" in c and c.median_area_ratio_bottom_over_top.notna().all()
    assert (tmp_path / "an" / "report.md").exists()


def test_from_run_refuses_a_summary_with_a_null_speed_in_one_line(runs, tmp_path, capsys):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(runs / "chamber", bad)
    s = json.loads((bad / "summary.json").read_text())
    s["speed_um_per_s"] = None  # a NaN speed is written as null
    (bad / "summary.json").write_text(json.dumps(s))
    assert main(["synth", "--from-run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "summary.json" in err


# ------------------------------------------------------------------ a run folder is checked (issue 29)
@pytest.fixture(scope="module")
def still(tmp_path_factory):
    """A 6 um chamber without the face sweep: its summary's shape is the final fields'."""
    d = tmp_path_factory.mktemp("still") / "run"
    assert main(["simulate", "chamber", "--preset", "draft", "--set", "max_time_s=4", "--set", "chamber_height_um=6",
                 "--set", "face_sweep_period_s=0", "--quiet", "--out", str(d)]) == 0
    return d


def _edited(src, tmp_path, edit):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(src, bad)
    s = json.loads((bad / "summary.json").read_text())
    edit(s)
    (bad / "summary.json").write_text(json.dumps(s))
    return bad


def _refusal(bad, tmp_path, capsys) -> str:
    assert main(["synth", "--from-run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    return err


def test_from_run_refuses_a_speed_the_timeseries_does_not_give(runs, tmp_path, capsys):
    """The fuzz finding: speed x10 in summary.json was rendered (cells at 10x the run's speed)."""
    v = json.loads((runs / "chamber" / "summary.json").read_text())["speed_um_per_s"]
    bad = _edited(runs / "chamber", tmp_path, lambda s: s.update(speed_um_per_s=10 * s["speed_um_per_s"]))
    err = _refusal(bad, tmp_path, capsys)
    assert f"{bad / 'summary.json'}: speed_um_per_s = {10 * v:.6g} um/s" in err
    assert f"{bad / 'timeseries.csv'} gives {v:.6g} um/s" in err


def test_from_run_refuses_a_chamber_height_the_fields_do_not_have(still, tmp_path, capsys):
    """The fuzz finding: a 6 um chamber's summary edited to 12 um was rendered as a 12 um chamber."""
    bad = _edited(still, tmp_path, lambda s: s["params"].update(chamber_height_um=12.0))
    err = _refusal(bad, tmp_path, capsys)
    assert "summary.json: params.chamber_height_um = 12 um" in err and "fields.npz" in err
    assert "faces 5.9" in err or "faces 6.0" in err


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s.update(contact_length_top_um=2 * s["contact_length_top_um"]), "contact_length_top_um = "),
    (lambda s: s.update(cell_length_um=s["cell_length_um"] + 3), "cell_length_um = "),
    (lambda s: s["params"].update(chamber_height_um=None), "params.chamber_height_um is null"),
    (lambda s: s["params"].update(adhesion_pN="30"), 'key params.adhesion_pN is "30" (expected a number)'),
    (lambda s: s["numerics"].update(nx=2 * s["numerics"]["nx"]), "numerics.nx = 160 but the fields"),
    (lambda s: s["numerics"].update(domain_x_um=100.0), "numerics.domain_x_um = 100 um but the grid x_um"),
    (lambda s: s.pop("steady"), "no key steady"),
])
def test_from_run_refuses_a_summary_its_files_contradict(runs, still, tmp_path, capsys, edit, expected):
    for src in (runs / "chamber", still):  # a face-swept run (window means) and a final-state one
        bad = _edited(src, tmp_path, edit)
        err = _refusal(bad, tmp_path, capsys)
        assert f"{bad / 'summary.json'}: " in err and expected in err, err
        import shutil
        shutil.rmtree(bad)


def test_from_run_final_state_contact_against_the_fields(still, tmp_path, capsys):
    bad = _edited(still, tmp_path, lambda s: s.update(contact_length_bottom_um=s["contact_length_bottom_um"] + 2))
    err = _refusal(bad, tmp_path, capsys)
    assert "contact_length_bottom_um = " in err and "fields.npz (the final phi) gives" in err


def test_from_run_refuses_a_truncated_fields_file_in_one_line(runs, tmp_path, capsys):
    """The fuzz finding: a truncated fields.npz crashed (BadZipFile)."""
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(runs / "chamber", bad)
    b = (bad / "fields.npz").read_bytes()
    for cut in (len(b) // 2, len(b) - 10, 0):
        (bad / "fields.npz").write_bytes(b[:cut])
        err = _refusal(bad, tmp_path, capsys)
        assert f"{bad / 'fields.npz'}: not a readable fields.npz" in err, err


def test_from_run_needs_the_runs_timeseries(runs, tmp_path, capsys):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(runs / "chamber", bad)
    (bad / "timeseries.csv").unlink()
    assert "no timeseries.csv" in _refusal(bad, tmp_path, capsys)
    (bad / "timeseries.csv").write_text("t_s,x_c_um\n0,1\n")
    assert f"{bad / 'timeseries.csv'}: missing column(s)" in _refusal(bad, tmp_path, capsys)


@pytest.mark.parametrize("extra, named", [
    (["--small"], "--small with --from-run"), (["--cache", "C"], "--cache with --from-run"),
    (["--preset", "draft"], "--preset with --from-run"), (["--jobs", "2"], "--jobs with --from-run"),
])
def test_from_run_refuses_the_options_it_makes_void(runs, tmp_path, capsys, extra, named):
    assert main(["synth", "--from-run", str(runs / "chamber"), *extra, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("extra, named", [(["--preset", "draft"], "--preset without --cache"),
                                          (["--jobs", "2"], "--jobs without --cache")])
def test_synth_refuses_model_stage_options_without_cache(tmp_path, capsys, extra, named):
    assert main(["synth", "--small", *extra, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and not (tmp_path / "o").exists()
