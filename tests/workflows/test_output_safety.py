"""Nothing lost, nothing mixed (issue 17): an output folder is claimed by one writer at a time
(two real processes), a failed command leaves nothing, --force replaces a cellwet folder as a
whole and never a user's files, files honour the umask, JSON is strict, tables are reproducible."""

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.analysis.io import write_ome_tiff
from cellwet.analysis.pipeline import track_stack
from cellwet.outputs import MARKER, OutDir, write_json
from cellwet.workflows.analyze import analyze_manifest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
from test_input_robustness import DT, PX, disc_movie  # noqa: E402


def cli(*args, **kw):
    """Start ``cellwet ARGS`` as a separate process (this checkout first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "cellwet.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture(scope="module")
def stacks(tmp_path_factory):
    d = tmp_path_factory.mktemp("stacks")
    write_ome_tiff(d / "a.ome.tif", disc_movie(n_t=10), axes="TYX", pixel_size_um=PX,
                   frame_interval_s=DT)
    m = disc_movie(n_t=10, seed=3)
    write_ome_tiff(d / "b.ome.tif", m[:, :, ::-1].copy(), axes="TYX", pixel_size_um=PX,
                   frame_interval_s=DT)
    return d


TRACK = ["--cell-diameter-um", "12.8", "--lag-s", "15"]


# ------------------------------------------------------------------------------- concurrency
def test_second_simulate_into_a_claimed_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    lock = tmp_path / ".run.cellwet.lock"
    a = cli("simulate", "single_substrate", "--preset", "draft", "--set", "max_time_s=60",
            "--set", "adhesion_pN=20", "--quiet", "--out", out)
    t0 = time.time()
    while not lock.exists() and a.poll() is None and time.time() - t0 < 30:
        time.sleep(0.02)
    assert lock.exists(), "the first run never claimed its folder"
    b = cli("simulate", "single_substrate", "--preset", "draft", "--set", "max_time_s=4",
            "--set", "adhesion_pN=25", "--quiet", "--out", out)
    _, err_b = b.communicate(timeout=120)
    _, err_a = a.communicate(timeout=300)
    assert a.returncode == 0, err_a
    assert b.returncode == 2 and "in use by another cellwet run" in err_b and "Traceback" not in err_b
    assert len(err_b.strip().splitlines()) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["params"]["adhesion_pN"] == 20.0 and s["sim_time_s"] == pytest.approx(60, abs=0.1) \
        or s["steady"]
    assert not lock.exists() and not list(tmp_path.glob(".run.cellwet-*"))


def test_two_concurrent_tracks_one_wins_and_its_result_is_kept(stacks, tmp_path):
    out = tmp_path / "tr"
    procs = [cli("track", stacks / n, *TRACK, "--out", out) for n in ("a.ome.tif", "b.ome.tif")]
    res = [p.communicate(timeout=120) for p in procs]
    rcs = [p.returncode for p in procs]
    assert sorted(rcs) == [0, 2], res
    win = rcs.index(0)
    loser_err = res[1 - win][1]
    assert ("in use by another cellwet run" in loser_err or "not empty" in loser_err)
    assert "Traceback" not in loser_err
    info = json.loads((out / "run.json").read_text())
    assert Path(info["input"]["path"]).name == ("a.ome.tif", "b.ome.tif")[win]
    n = pd.read_csv(out / "tracks.csv")["particle"].nunique()
    assert f"tracked {n} cells" in res[win][0]


# ------------------------------------------------------------------------------- --force, failures
def test_force_replaces_an_old_cellwet_folder_as_a_whole(stacks, tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    for name in ("report.md", "stats.csv", "conditions.csv", "cells.csv", "tracks.csv"):
        (out / name).write_text("old\n")
    with pytest.raises(CellwetError, match="not empty"):
        track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0)
    track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0, force=True)
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "cells.csv", "run.json", "tracks.csv",
                                                        "labels.tif", "tracks.xml"])
    assert (out / "tracks.csv").read_text().startswith("frame,x,y,particle")
    # and a committed cellwet folder is replaced again as a whole
    track_stack(str(stacks / "b.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0, force=True)
    assert json.loads((out / "run.json").read_text())["input"]["path"].endswith("b.ome.tif")


def test_force_never_deletes_files_cellwet_did_not_write(stacks, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "my_notes.txt").write_text("precious\n")
    (out / "tracks.csv").write_text("old\n")
    with pytest.raises(CellwetError, match="my_notes.txt"):
        track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, force=True)
    assert (out / "my_notes.txt").read_text() == "precious\n" and (out / "tracks.csv").read_text() == "old\n"


def test_force_keeps_a_users_experiment_folder_whose_names_an_old_release_also_wrote(stacks, tmp_path):
    # images/ and manifest.csv are names cellwet synth wrote, but without the marker they are the user's
    out = tmp_path / "userexp"
    (out / "images").mkdir(parents=True)
    (out / "images" / "raw_movie.tif").write_bytes(b"movie")
    (out / "manifest.csv").write_text("path,kind\n")
    with pytest.raises(CellwetError, match="images, manifest.csv"):
        track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, force=True)
    assert (out / "images" / "raw_movie.tif").read_bytes() == b"movie"


def test_force_keeps_what_a_user_added_to_a_committed_cellwet_folder(stacks, tmp_path):
    out = tmp_path / "res"
    track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0)
    (out / "my_analysis_notes.txt").write_text("precious\n")
    with pytest.raises(CellwetError, match="my_analysis_notes.txt"):
        track_stack(str(stacks / "b.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0, force=True)
    assert (out / "my_analysis_notes.txt").read_text() == "precious\n"


def test_a_failed_analyze_leaves_no_folder(stacks, tmp_path, monkeypatch):
    bad = tmp_path / "cut.tif"
    data = (stacks / "b.ome.tif").read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    m = tmp_path / "manifest.csv"
    head = ("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
            "frame_interval_s\n")
    m.write_text(head + f"{stacks / 'a.ome.tif'},dic,1,5,PDMS,,,\n{bad},dic,2,5,PDMS,,{PX},{DT}\n")
    with pytest.raises(CellwetError, match="cut.tif: file is truncated"):
        analyze_manifest(str(m), out=str(tmp_path / "analysis"))
    assert not (tmp_path / "analysis").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".analysis")]
    # a failure after the tables were written (the report) leaves nothing either
    import cellwet.workflows.analyze as wf  # write_report as the workflow imported it

    def broken_report(*a, **k):
        raise CellwetError("report: disk full")

    monkeypatch.setattr(wf, "write_report", broken_report)
    m.write_text(head + f"{stacks / 'a.ome.tif'},dic,1,5,PDMS,,,\n")
    with pytest.raises(CellwetError, match="disk full"):
        analyze_manifest(str(m), out=str(tmp_path / "analysis"))
    assert not (tmp_path / "analysis").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".analysis")]


def test_outdir_removes_its_staging_on_error_and_releases_the_claim(tmp_path):
    out = tmp_path / "o"
    with pytest.raises(RuntimeError):
        with OutDir(out) as tmp:
            (tmp / "x.csv").write_text("1\n")
            raise RuntimeError("boom")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    with OutDir(out) as tmp:
        (tmp / "x.csv").write_text("1\n")
    assert (out / "x.csv").read_text() == "1\n"


# ------------------------------------------------------------------------------- modes, JSON
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_output_files_honour_the_umask(stacks, tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        out = tmp_path / "m"
        track_stack(str(stacks / "a.ome.tif"), out=str(out), cell_diameter_um=12.8, lag_s=15.0)
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert modes and all(m == mode for m in modes.values()), modes
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask


def _strict(text):
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_json_outputs_are_strict(tmp_path):
    p = tmp_path / "x.json"
    write_json(p, {"a": math.nan, "b": [math.inf, np.float64("nan"), np.float32(1.5)],
                   "c": {"d": -math.inf, "e": np.array([1.0, np.nan])}, "f": np.int64(3)})
    d = _strict(p.read_text())
    assert d == {"a": None, "b": [None, None, 1.5], "c": {"d": None, "e": [1.0, None]}, "f": 3}


def test_simulate_summary_is_strict_json_and_a_short_run_is_refused(tmp_path):
    from cellwet.workflows.simulate import simulate_scene
    from cellwet.sim.scene import build_scene

    with pytest.raises(CellwetError, match="max_time_s = 1e-09 s: a speed needs at least two samples"):
        simulate_scene(build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 1e-9}),
                       tmp_path / "short", progress=False)
    with pytest.raises(CellwetError, match="sample_every_s = 1e\\+09"):
        simulate_scene(build_scene("single_substrate", preset_name="draft",
                                   sets={"sample_every_s": 1e9}), tmp_path / "short", progress=False)
    assert not (tmp_path / "short").exists()
    s = simulate_scene(build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 2.0}),
                       tmp_path / "ok", progress=False)
    d = _strict((tmp_path / "ok" / "summary.json").read_text())
    assert math.isfinite(d["speed_um_per_s"]) and d["speed_um_per_s"] == pytest.approx(s["speed_um_per_s"])
    assert oct((tmp_path / "ok" / "summary.json").stat().st_mode & 0o777) != oct(0o600)


def test_corrupt_checkpoint_is_named_on_resume(tmp_path, capsys):
    from cellwet.cli import main

    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(b"PK\x03\x04 not really a zip")
    rc = main(["simulate", "single_substrate", "--preset", "draft", "--resume", "--quiet",
               "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "checkpoint.npz: corrupt or unreadable" in err[0]


def test_memory_is_estimated_before_a_huge_grid_is_allocated(tmp_path):
    from cellwet.sim.params import estimate_memory_bytes
    from cellwet.workflows.simulate import simulate_scene
    from cellwet.sim.scene import build_scene

    sc = build_scene("single_substrate", preset_name="draft", sets={"grid": 200000})
    assert estimate_memory_bytes(sc.numerics) > 2 ** 40
    with pytest.raises(CellwetError, match=r"grid 200000x200000: a run needs about .* GiB"):
        simulate_scene(sc, tmp_path / "huge", progress=False)
    assert not (tmp_path / "huge").exists()


# ------------------------------------------------------------------------------- reproducibility
def test_figure_tables_carry_no_timings(tmp_path):
    from cellwet.outputs import write_csv
    from cellwet.paper.figures import FIGURES
    from cellwet.paper.reproduce import figure_table, timing_table

    fig = FIGURES["fig2"]
    specs = fig.specs("standard")

    def results(wall):
        return [{**dict(s.labels), "speed_um_per_s": 0.1 + 0.01 * i, "effective_height_um": 5.0,
                 "steady": True, "sim_time_s": 100.0, "error": "", "wall_s": wall + i}
                for i, s in enumerate(specs)]

    a, b = figure_table(fig, results(3.0)), figure_table(fig, results(97.5))
    assert "wall_s" not in a.columns
    write_csv(tmp_path / "a.csv", a)
    write_csv(tmp_path / "b.csv", b)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    t = timing_table(fig, "fig2", results(3.0))
    assert list(t["wall_s"]) == [3.0 + i for i in range(len(specs))] and set(t["figure"]) == {"fig2"}


def test_track_tables_are_byte_identical_for_the_same_input(stacks, tmp_path):
    for n in ("x", "y"):
        track_stack(str(stacks / "a.ome.tif"), out=str(tmp_path / n), cell_diameter_um=12.8, lag_s=15.0)
    for f in ("tracks.csv", "cells.csv"):
        assert (tmp_path / "x" / f).read_bytes() == (tmp_path / "y" / f).read_bytes()


def test_empty_cache_file_is_named_discarded_and_recomputed(tmp_path):
    import io

    from cellwet.sim.sweep import run_sweep, spec

    s = spec("static_wetting", "draft", {}, max_time_s=1.0)
    (tmp_path / f"{s.key()}.json").write_text("")
    stream = io.StringIO()
    r = run_sweep([s], tmp_path, stream=stream)[0]
    assert "is corrupt" in stream.getvalue() and f"{s.key()}.json" in stream.getvalue()
    assert r["error"] == "" and math.isfinite(r["speed_um_per_s"])
    assert json.loads((tmp_path / f"{s.key()}.json").read_text())["sim_time_s"] == pytest.approx(1.0)


def test_scheduler_without_distributed_is_one_line(tmp_path, monkeypatch):
    from cellwet.paper.reproduce import reproduce

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(CellwetError, match="needs the `distributed` package"):
        reproduce(["fig2"], out=tmp_path / "r", preset="draft", scheduler="tcp://127.0.0.1:1")
    assert not (tmp_path / "r").exists()


def test_sigterm_leaves_no_staging_and_no_claim_but_the_checkpoint(tmp_path):
    import signal

    out = tmp_path / "run"
    a = cli("simulate", "single_substrate", "--preset", "draft", "--set", "max_time_s=200", "--quiet",
            "--out", out)
    t0 = time.time()
    while (not list(tmp_path.glob(".run.cellwet-tmp-*/checkpoint.npz")) and a.poll() is None
           and time.time() - t0 < 60):
        time.sleep(0.02)
    assert a.poll() is None, "the run ended before its first checkpoint"
    a.send_signal(signal.SIGTERM)
    _, err = a.communicate(timeout=60)
    assert a.returncode == 128 + signal.SIGTERM and "Traceback" not in err
    # no staging, no claim: only the checkpoint, in place, to --resume from
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "checkpoint.npz"]
    b = cli("simulate", "single_substrate", "--preset", "draft", "--set", "max_time_s=30",
            "--quiet", "--resume", "--out", out)
    _, err = b.communicate(timeout=300)
    assert b.returncode == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["sim_time_s"] == pytest.approx(30, abs=0.1) or s["steady"]
