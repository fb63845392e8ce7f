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
