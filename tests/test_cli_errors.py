"""No CLI path prints a traceback (issue 17): a battery of bad invocations, run in a separate
process, each answered with one line naming the file or parameter and exit 2; and the last line
of defence for what nobody foresaw (one line, the traceback in a log file, exit 1)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tifffile

ROOT = Path(__file__).resolve().parents[1]

HARNESS = r"""
import contextlib, io, json, sys
cases = json.loads(sys.stdin.read())
from cellwet.cli import main
out = []
for argv, block in cases:
    saved = {m: sys.modules.get(m) for m in block}
    for m in block:
        sys.modules[m] = None  # as if not installed
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
    for m, v in saved.items():
        if v is None:
            sys.modules.pop(m, None)
        else:
            sys.modules[m] = v
    out.append({"argv": argv, "rc": rc, "err": err.getvalue(), "out": std.getvalue()})
print(json.dumps(out))
"""


def run_battery(cases, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), CELLWET_LOG_DIR=str(tmp_path / "logs"))
    p = subprocess.run([sys.executable, "-c", HARNESS], input=json.dumps(cases), cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    rng = np.random.default_rng(0)
    movie = rng.integers(0, 1000, (6, 40, 50)).astype(np.uint16)
    tifffile.imwrite(d / "m.tif", movie, photometric="minisblack")
    nan = movie.astype(np.float32)
    nan[4, 3, 3] = np.nan
    tifffile.imwrite(d / "nan.tif", nan, photometric="minisblack")
    tifffile.imwrite(d / "nan2d.tif", nan[4], photometric="minisblack")
    tifffile.imwrite(d / "m2d.tif", movie[0], photometric="minisblack")
    tifffile.imwrite(d / "rgb.tif", rng.integers(0, 255, (6, 40, 50, 3)).astype(np.uint8), photometric="rgb")
    data = (d / "m.tif").read_bytes()
    (d / "cut.tif").write_bytes(data[: len(data) // 2])
    (d / "ambiguous").mkdir()
    for n in ("a_1.tif", "b_2.tif"):
        tifffile.imwrite(d / "ambiguous" / n, movie[0], photometric="minisblack")
    (d / "scan.nd2").write_bytes(bytes(64))
    (d / "notatiff.tif").write_bytes(b"hello")
    head = "path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,frame_interval_s\n"
    for name, rows in {"m_day": "m.tif,dic,,5,PDMS,,1,15\n", "m_path": ",dic,1,5,PDMS,,1,15\n",
                       "m_dup": "m.tif,dic,1,5,PDMS,,1,15\nm.tif,dic,2,5,PDMS,,1,15\n",
                       "m_neg": "m.tif,dic,1,-6,PDMS,,1,15\n", "m_inf": "m.tif,dic,1,inf,PDMS,,1,15\n",
                       "m_kind": "m.tif,brightfield,1,5,PDMS,,1,15\n"}.items():
        (d / f"{name}.csv").write_text(head + rows)
    (d / "empty.csv").write_text("")
    (d / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (d / "p3.toml").write_text('name = "x"\nparams = 3\n')
    (d / "nabc.toml").write_text('numerics = "abc"\n')
    (d / "bin.toml").write_bytes(bytes(range(256)))
    (d / "bad.toml").write_text("[params\n")
    ck = d / "resume"
    ck.mkdir()
    (ck / "checkpoint.npz").write_bytes(b"\x00" * 100)
    (d / "nosummary").mkdir()
    (d / "nosummary" / "summary.json").write_text('{"speed_um_per_s": 0.1}')
    (d / "badjson").mkdir()
    (d / "badjson" / "summary.json").write_text("{not json")
    (d / "exp").mkdir()
    (d / "exp" / "cells.csv").write_text("day,chamber_height_um,bottom_coating\n1,5,PDMS\n")
    (d / "exp_empty").mkdir()
    (d / "exp_empty" / "cells.csv").write_text("")
    (d / "model.csv").write_text("chamber_height_um,bottom_coating,speed_um_per_s\n5,PDMS,0.1\n")
    (d / "afile").write_text("x")
    tifffile.imwrite(d / "o.ome.tif", movie, ome=True, photometric="minisblack",
                     metadata={"axes": "TYX", "PhysicalSizeX": 1.0})
    b = bytearray((d / "o.ome.tif").read_bytes())
    i = b.find(b"<Pixels")
    b[i:i + 7] = b"<Pixelz"
    (d / "badxml.ome.tif").write_bytes(bytes(b))
    (d / "model_text.csv").write_text("chamber_height_um,bottom_coating,speed_um_per_s\nfive,PDMS,0.1\n")
    (d / "exp_ok").mkdir()
    (d / "exp_ok" / "cells.csv").write_text("day,chamber_height_um,bottom_coating,vx_um_per_s\n1,5,PDMS,0.1\n")
    (d / "m_short.csv").write_text(head + "o.ome.tif,dic,1,5,PDMS,40,,15\n")
    (d / "huge.tif").write_bytes((d / "m.tif").read_bytes())
    big = movie.astype(np.float64)
    big[2, 1, 1] = 1e300
    tifffile.imwrite(d / "big.tif", big, photometric="minisblack")
    return d


def cases(d: Path, out: Path):
    o = lambda n: ["--out", str(out / n)]  # noqa: E731
    f = lambda n: str(d / n)  # noqa: E731
    trk = ["--pixel-size-um", "1", "--frame-interval-s", "15"]
    return [
        # (argv, word the one line must hold, modules to block)
        (["track", f("m.tif"), "--pixel-size-um", "inf", *o("t1")], "--pixel-size-um", []),
        (["track", f("m.tif"), "--pixel-size-um", "nan", *o("t1")], "--pixel-size-um", []),
        (["track", f("m.tif"), "--pixel-size-um", "1e-6", "--frame-interval-s", "15", *o("t1")],
         "pixel size 1e-06 um", []),
        (["track", f("m.tif"), *trk, "--cell-diameter-um", "inf", *o("t1")], "--cell-diameter-um", []),
        (["track", f("m.tif"), *trk, "--frame-interval-s", "-3", *o("t1")], "--frame-interval-s", []),
        (["track", f("nan.tif"), *trk, *o("t1")], "nan.tif, frame 4", []),
        (["track", f("rgb.tif"), *trk, *o("t1")], "--channel", []),
        (["track", f("rgb.tif"), *trk, "--channel", "7", *o("t1")], "--channel 7", []),
        (["track", f("m.tif"), *trk, "--series", "2", *o("t1")], "--series 2", []),
        (["track", f("cut.tif"), *trk, *o("t1")], "truncated", []),
        (["track", f("ambiguous"), *trk, *o("t1")], "ambiguous", []),
        (["track", f("scan.nd2"), *trk, *o("t1")], "cellwet[vendor]", []),
        (["track", f("notatiff.tif"), *trk, *o("t1")], "notatiff.tif", []),
        (["track", f("missing.tif"), *trk, *o("t1")], "missing.tif", []),
        (["track", f("m2d.tif"), *trk, *o("t1")], "at least 2 frames", []),
        (["track", f("m.tif"), *trk, "--out", f("afile")], "afile", []),
        (["track", f("m.tif"), "--modality", "xray", *o("t1")], "--modality", []),
        (["track", f("m.tif"), *trk, "--lag-s", "0", *o("t1")], "--lag-s", []),
        (["contact", f("nan2d.tif"), f("m2d.tif"), "--pixel-size-um", "1", *o("c1")], "nan2d.tif, frame 0", []),
        (["contact", f("m.tif"), f("m2d.tif"), "--pixel-size-um", "1", *o("c1")], "same frames", []),
        (["analyze", f("m_day.csv"), *o("a1")], "day is empty", []),
        (["analyze", f("m_path.csv"), *o("a1")], "path is empty", []),
        (["analyze", f("m_dup.csv"), *o("a1")], "listed once", []),
        (["analyze", f("m_neg.csv"), *o("a1")], "chamber_height_um = -6", []),
        (["analyze", f("m_inf.csv"), *o("a1")], "chamber_height_um = inf", []),
        (["analyze", f("m_kind.csv"), *o("a1")], "brightfield", []),
        (["analyze", f("empty.csv"), *o("a1")], "empty.csv", []),
        (["analyze", f("binary.csv"), *o("a1")], "binary.csv", []),
        (["analyze", f("nothere.csv"), *o("a1")], "nothere.csv", []),
        (["simulate", "single_substrate", "--set", "grid=200000", *o("s1")], "GiB", []),
        (["simulate", "single_substrate", "--set", "max_time_s=1e-9", *o("s1")], "max_time_s", []),
        (["simulate", "single_substrate", "--set", "sample_every_s=1e9", *o("s1")], "sample_every_s", []),
        (["simulate", "single_substrate", "--set", "dt_s=nan", *o("s1")], "dt_s", []),
        (["simulate", "single_substrate", "--set", "grid=abc", *o("s1")], "grid", []),
        (["simulate", "single_substrate", "--set", "bogus=1", *o("s1")], "bogus", []),
        (["simulate", "single_substrate", "--set", "novalue", *o("s1")], "KEY=VALUE", []),
        (["simulate", "single_substrate", "--set", "max_time_s=1", "--set", "max_time_s=2", *o("s1")],
         "--set max_time_s: given twice", []),
        (["simulate", f("p3.toml"), *o("s1")], "params = 3", []),
        (["simulate", f("nabc.toml"), *o("s1")], "numerics = 'abc'", []),
        (["simulate", f("bin.toml"), *o("s1")], "bin.toml", []),
        (["simulate", f("bad.toml"), *o("s1")], "bad.toml", []),
        (["simulate", "nosuchscene", *o("s1")], "nosuchscene", []),
        (["simulate", "single_substrate", "--preset", "draft", "--resume", "--out", f("resume")],
         "checkpoint.npz: corrupt", []),
        (["simulate", "single_substrate", "--preset", "huge", *o("s1")], "preset", []),
        (["reproduce", "fig2", "--scheduler", "tcp://127.0.0.1:1", *o("r1")], "distributed", ["distributed"]),
        (["reproduce", "fig99", *o("r1")], "fig99", []),
        (["theory", "point", "--height-um", "nan"], "height_um", []),
        (["theory", "point", "--height-um", "inf"], "height_um", []),
        (["theory", "point", "--height-um", "4", "--band-width-um", "-2"], "band_width_um", []),
        (["theory", "point", "--height-um", "4", "--stress-pN-per-um", "nan"], "stress_pN_per_um", []),
        (["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--viscosity-pN-s-per-um", "nan"],
         "viscosity", []),
        (["theory", "two-rect", "--h1-um", "4", "--h2-um", "inf"], "h2_um", []),
        (["theory", "check", "--dx-um", "1e-6", *o("th")], "dx_um", []),
        (["theory", "check", "--dx-um", "100", *o("th")], "--dx-um) = 100 um does not resolve the interface", []),
        (["theory", "check", "--dx-um", "5", *o("th")], "expected at most 0.5 um", []),
        (["theory", "predict", f("nosummary")], "missing key", []),
        (["theory", "predict", f("badjson")], "summary.json", []),
        (["theory", "predict", f("nothere")], "nothere", []),
        (["compare", "--experiment", f("exp"), "--model", f("model.csv"), *o("cmp")], "vx_um_per_s", []),
        (["compare", "--experiment", f("exp_empty"), "--model", f("model.csv"), *o("cmp")], "empty", []),
        (["compare", "--experiment", f("nothere"), "--model", f("model.csv"), *o("cmp")], "nothere", []),
        (["track", f("m.tif"), *trk, "--out", ""], "--out", []),
        (["track", f("badxml.ome.tif"), "--frame-interval-s", "15", *o("t1")], "OME-XML metadata is malformed", []),
        (["track", f("big.tif"), *trk, *o("t1")], "big.tif, frame 2", []),
        (["analyze", f("m_short.csv"), *o("a1")], "row 2: chamber_length_um = 40", []),
        (["compare", "--experiment", f("exp_ok"), "--model", f("model_text.csv"), *o("cmp")],
         "chamber_height_um = five", []),
        (["track"], "required", []),
        ([], "required", []),
        (["nosuchcommand"], "nosuchcommand", []),
        (["synth", "--seed", "-1", *o("sy")], "--seed", []),
        (["bench", "--suite", "sim", "--window-s", "inf", *o("b")], "--window-s", []),
        # an option of another suite is refused, not ignored
        (["bench", "--suite", "speed", "--presets", "nope", *o("b")], "--presets", []),
        (["bench", "--suite", "profile", "--scene", "chamber", *o("b")], "--scene", []),
        (["bench", "--suite", "rows", "--scene", "chamber", *o("b")], "--scene", []),
        (["bench", "--suite", "extremes", "--window-s", "5", *o("b")], "--window-s", []),
        (["bench", "--suite", "sim", "--large", *o("b")], "--large", []),
        # issue 29: every numeric option of validate and bench is range-checked before anything runs,
        # naming the option and its range; an empty or repeated preset name is refused
        (["validate", "--eps", "1e9", *o("v")], "argument --eps: expected an interface width from 0.5 to 4 um", []),
        (["validate", "--eps", "0.1", *o("v")], "argument --eps: expected an interface width", []),
        (["validate", "--young-adhesion", "45", *o("v")], "argument --young-adhesion: expected an adhesion", []),
        (["validate", "--study", "convergence", "--convergence-nx", "0", *o("v")],
         "argument --convergence-nx: expected an even grid size from 16 to 1024, got '0'", []),
        (["validate", "--study", "convergence", "--convergence-nx", "63", *o("v")], "--convergence-nx", []),
        (["validate", "--study", "convergence", "--finest-nx", "1", *o("v")],
         "argument --finest-nx: expected a grid size from 16 to 1024, got '1'", []),
        (["validate", "--study", "convergence", "--finest-nx", "32", *o("v")],
         "--finest-nx 32: expected at least 96: a convergence study needs two grids of its ladder", []),
        (["validate", "--max-time-s", "0.01", *o("v")], "argument --max-time-s: expected a time limit from 2", []),
        (["validate", "--study", "young", "--finest-nx", "64", *o("v")],
         "--finest-nx: only for --study convergence", []),
        (["validate", "--study", "fig2", "--eps", "1", *o("v")], "--eps: only for --study young", []),
        (["bench", "--suite", "placement", "--presets", "draft,,standard", *o("b")],
         "--presets: expected comma-separated preset or variant names, got an empty name in 'draft,,standard'", []),
        (["bench", "--suite", "rows", "--presets", "draft,draft", *o("b")], "got 'draft' twice", []),
        (["bench", "--suite", "sim", "--window-s", "0.001", *o("b")], "argument --window-s: expected a window", []),
        (["bench", "--suite", "extremes", "--jobs", "2", *o("b")], "--jobs: only for --suite", []),
        (["bench", "--suite", "continuation", "--quick", *o("b")], "--quick: only for --suite", []),
        (["simulate", "single_substrate", "--checkpoint-every-s", "0", *o("s1")], "--checkpoint-every-s", []),
    ]


def test_no_bad_invocation_prints_a_traceback(files, tmp_path):
    battery = cases(files, tmp_path)
    res = run_battery([[a, b] for a, _, b in battery], tmp_path)
    problems = []
    for (argv, word, _), r in zip(battery, res):
        lines = r["err"].strip().splitlines()
        if r["rc"] != 2 or "Traceback" in r["err"] or len(lines) != 1 or word not in lines[0]:
            problems.append(f"{argv}: rc={r['rc']} err={r['err'][-300:]!r}")
    assert not problems, "\n".join(problems)
    # nothing was left behind by the refusals
    assert not [p for p in tmp_path.iterdir() if p.name not in ("logs",)]


def test_console_entry_point_in_a_real_process(files, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for argv, word in ((["track", str(files / "cut.tif"), "--pixel-size-um", "1", "--out",
                         str(tmp_path / "x")], "truncated"),
                       (["track", str(files / "m.tif"), "--pixel-size-um", "inf", "--out",
                         str(tmp_path / "x")], "--pixel-size-um")):
        p = subprocess.run([sys.executable, "-m", "cellwet.cli", *argv], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and word in p.stderr


def test_unexpected_exception_is_one_line_with_a_log(tmp_path, monkeypatch, capsys):
    import cellwet.cli as cli

    def boom(args):
        raise RuntimeError("boom in the scenes listing")

    monkeypatch.setattr(cli, "_cmd_scenes", boom)
    monkeypatch.setenv("CELLWET_LOG_DIR", str(tmp_path))
    rc = cli.main(["scenes"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert "internal error (RuntimeError: boom in the scenes listing), details in" in err[0]
    log = Path(err[0].rsplit("details in ", 1)[1])
    assert log.parent == tmp_path and "Traceback" in log.read_text() and "boom" in log.read_text()


def test_library_warnings_are_one_line(monkeypatch):
    import warnings

    import cellwet.cli as cli

    monkeypatch.setattr(warnings, "formatwarning", warnings.formatwarning)  # restored after
    cli._one_line_warnings()
    text = warnings.formatwarning("something\nodd", RuntimeWarning, "x.py", 1, "source line")
    assert text == "cellwet: warning: something odd (RuntimeWarning)\n"


def test_out_that_holds_an_input_the_current_folder_or_a_link_is_refused(tmp_path, monkeypatch, capsys):
    import numpy as np
    import tifffile

    from cellwet.cli import main

    data = tmp_path / "data"
    data.mkdir()
    tifffile.imwrite(data / "movie.tif", np.zeros((4, 32, 32), np.uint8), photometric="minisblack")
    (tmp_path / "link").symlink_to(data, target_is_directory=True)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    for argv, word in ((["track", str(data / "movie.tif"), "--out", str(data), "--force"], "holds the input"),
                       (["track", str(data / "movie.tif"), "--out", str(work), "--force"], "current folder"),
                       (["track", str(data / "movie.tif"), "--out", str(tmp_path), "--force"], "current folder"),
                       (["track", str(data / "movie.tif"), "--out", str(tmp_path / "link"), "--force"],
                        "symbolic link")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert word in err and "\n" not in err
    assert sorted(p.name for p in data.iterdir()) == ["movie.tif"]  # nothing written, nothing lost


def test_validate_ranges_are_the_librarys_and_it_refuses_them_too(tmp_path):
    """The command line's ranges for validate (parse time, without importing the numerics) are
    cellwet.paper.validation's, which refuses the same values before anything runs."""
    from cellwet import CellwetError
    from cellwet.paper import validation as v

    cases = [("--eps", "eps_list", [v.EPS_RANGE_UM[0] - 0.01], [v.EPS_RANGE_UM[1]]),
             ("--young-adhesion", "young_adhesions", [v.YOUNG_ADHESION_RANGE_PN[1]], [39.0]),
             ("--convergence-nx", "convergence_nx", [v.NX_RANGE[1] + 2], [v.NX_RANGE[0], v.NX_RANGE[0] + 2]),
             ("--finest-nx", "finest_nx", v.NX_RANGE[0] - 1, 96),
             ("--max-time-s", "max_time_s", v.MAX_TIME_RANGE_S[0] / 2, v.MAX_TIME_RANGE_S[1])]
    from cellwet.cli import build_parser

    parser = build_parser()
    for option, key, bad, good in cases:
        with pytest.raises(CellwetError, match=f"^{option} "):
            v.check_options(**{key: bad})
        v.check_options(**{key: good})
        for value, ok in ((bad, False), (good, True)):
            text = str(value[0] if isinstance(value, list) else value)
            if ok:
                parser.parse_args(["validate", option, text, "--out", "o"])
            else:
                with pytest.raises(SystemExit):
                    parser.parse_args(["validate", option, text, "--out", "o"])
    # a convergence study needs two of its grids: 80 keeps only 64 of the ladder; nor does naming a grid
    # finer than the cap, or one twice, leave the ladder the user named
    with pytest.raises(CellwetError, match="^--finest-nx 80: expected at least 96: a convergence study needs two"):
        v.check_options(studies=("convergence",), finest_nx=80)
    with pytest.raises(CellwetError, match="^--convergence-nx 256: expected a grid no finer than --finest-nx 128"):
        v.check_options(studies=("convergence",), finest_nx=128, convergence_nx=[64, 256])
    with pytest.raises(CellwetError, match="^--convergence-nx 128: expected at least two grids"):
        v.check_options(studies=("convergence",), convergence_nx=[128], finest_nx=256)
    with pytest.raises(CellwetError, match="^--convergence-nx 64: expected each grid once"):
        v.check_options(studies=("convergence",), convergence_nx=[64, 64])
    with pytest.raises(CellwetError, match="^--finest-nx 100: expected at least 128: a convergence study needs two"):
        v.check_options(studies=("convergence",), quick=True, finest_nx=100)
    assert not (tmp_path / "o").exists()
