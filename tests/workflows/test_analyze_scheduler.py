"""``cellwet analyze --scheduler``: the per-file work (stacks and confocal pairs) on a Dask cluster
gives the tables of the local run, and the progress line names the cluster."""

import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main
from cellwet.progress import configure_logging
from cellwet.synth.experiment import render_footprints


def experiment(tmp_path, n=3, pair=False):
    rows = []
    if pair:  # one confocal pair: two footprints, 12 x 9 um below, 8 x 9 um above
        for face, length in (("bottom", 12.0), ("top", 8.0)):
            img = render_footprints((96, 320), [(20.0, 12.0, length, 9.0, 0.0), (55.0, 12.0, length, 9.0, 0.1)],
                                    pixel_size_um=0.25, rng=np.random.default_rng(len(face)))
            write_ome_tiff(tmp_path / f"c_{face}.ome.tif", img, axes="YX", pixel_size_um=0.25)
            rows.append(f"c_{face}.ome.tif,confocal_{face},1,5,PDMS,300,,,,p1")
    for i in range(n):
        lab = np.zeros((10, 60, 200), np.uint16)
        for t in range(10):
            lab[t, 20:30, 60 + (i + 1) * t:70 + (i + 1) * t] = 5
        write_ome_tiff(tmp_path / f"s{i}.ome.tif",
                       np.random.default_rng(i).integers(90, 110, lab.shape).astype(np.uint16),
                       axes="TYX", pixel_size_um=1.0, frame_interval_s=15.0)
        tifffile.imwrite(tmp_path / f"m{i}.tif", lab)
        rows.append(f"s{i}.ome.tif,dic,{i + 1},5,PDMS,300,,,m{i}.tif,")
    man = tmp_path / "manifest.csv"
    man.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                   "frame_interval_s,masks,sample\n" + "\n".join(rows) + "\n")
    return man


def test_analyze_on_a_dask_cluster_matches_the_local_run(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    man = experiment(tmp_path, pair=True)
    assert main(["analyze", str(man), "--out", str(tmp_path / "local")]) == 0
    try:
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                      dashboard_address=None) as cluster:
            addr = cluster.scheduler_address
            assert main(["-v", "analyze", str(man), "--scheduler", addr, "--out", str(tmp_path / "dask")]) == 0
    finally:
        configure_logging(0)
    assert f"analyze: 3 stack(s) and 1 confocal pair(s) on the Dask cluster {addr}" in capsys.readouterr().err
    for name in ("cells.csv", "tracks.csv", "outlines.csv"):
        a, b = (pd.read_csv(tmp_path / d / name) for d in ("local", "dask"))
        pd.testing.assert_frame_equal(a, b)
    cells = pd.read_csv(tmp_path / "dask" / "cells.csv")
    dic = cells[cells.source == "dic"].sort_values("day")
    np.testing.assert_allclose(dic.vx_um_per_s, np.array([1, 2, 3]) / 15.0, atol=1e-12)
    conf = cells[cells.source == "confocal"]
    assert len(conf) == 2 and np.allclose(conf.area_ratio_bottom_over_top, 1.5, atol=0.05)


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")

    class QuickClient(distributed.Client):
        def __init__(self, address=None, *args, timeout=None, **kw):
            super().__init__(address, *args, timeout="0.5s", **kw)

    monkeypatch.setattr(distributed, "Client", QuickClient)
    man = experiment(tmp_path, n=1)
    assert main(["analyze", str(man), "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scheduler 'tcp://127.0.0.1:1': cannot connect" in err
    assert not (tmp_path / "x").exists()


def test_a_file_that_fails_on_two_processes_is_one_line_and_writes_nothing(tmp_path, capsys):
    man = experiment(tmp_path, n=2, pair=True)
    (tmp_path / "c_top.ome.tif").write_text("not a tiff")
    assert main(["analyze", str(man), "--jobs", "2", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "c_top.ome.tif" in err and "cannot read as TIFF" in err and "Traceback" not in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()
