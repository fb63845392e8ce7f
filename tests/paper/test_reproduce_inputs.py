"""`cellwet reproduce`: what a review's fuzzing found taken wrongly. A user's folder is never written
over by the resume every reproduce does; a figure named twice, an option given twice, a readings
file nested too deeply, an out-of-range value that the runs would not use, a --scheduler that is no
address and an output entry of the other kind (a file named cache) are one line and exit 2, before any
folder is made or written; a claim on runs that the time limit stopped says so; no table prints -0.0."""

import json
import shutil

import pytest

from cellwet.cli import main


def test_a_users_folder_is_not_written_over_by_reproduces_resume(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "s3.csv").write_text("my data\n")
    (out / "claims.md").write_text("my notes\n")
    assert main(["reproduce", "s3", "--preset", "draft", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"output folder {out} is not empty and holds no cellwet cache" in err[0]
    assert (out / "s3.csv").read_text() == "my data\n" and (out / "claims.md").read_text() == "my notes\n"
    assert sorted(p.name for p in out.iterdir()) == ["claims.md", "s3.csv"]


def test_a_folder_of_its_own_named_cache_does_not_make_a_users_folder_cellwets(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "cache").mkdir(parents=True)
    (out / "cache" / "notes.json").write_text('{"mine": 1}')
    (out / "claims.md").write_text("my notes\n")
    assert main(["reproduce", "s3", "--preset", "draft", "--out", str(out)]) == 2
    assert "holds no cellwet cache" in capsys.readouterr().err
    assert (out / "claims.md").read_text() == "my notes\n"


@pytest.mark.parametrize("argv, text", [
    (["reproduce", "s3", "s3", "--preset", "draft"], "figure s3: named twice"),
    (["reproduce", "s3", "--preset", "bogus"], "--preset bogus: not a preset"),
    (["reproduce", "s3", "--preset", "standard", "--preset", "draft"], "--preset: given twice"),
    (["reproduce", "s3", "--preset=standard", "--preset", "draft"], "--preset: given twice"),
    (["theory", "point", "--height-um", "4", "--height-um", "8"], "--height-um: given twice"),
    (["reproduce", "s3", "--preset", "draft", "--set", "band_fraction=2"],
     "parameter band_fraction: expected a number in (0, 1], got 2.0"),
])
def test_an_input_taken_wrongly_before_is_one_line_and_exit_2(argv, text, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "o")] if argv[0] == "reproduce" else argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_readings_file_nested_too_deeply_is_not_valid_toml(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("[a]\nsets = { x = " + "[" * 5000 + "]" * 5000 + " }\n")
    assert main(["reproduce", "s3", "--preset", "draft", "--matrix", str(deep), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--matrix {deep}: not valid TOML" in err[0]


def test_a_claim_that_counts_its_own_runs_is_not_counted_again_by_its_figure():
    import pandas as pd

    from cellwet.paper.figures import claim
    from cellwet.paper.reproduce import steadiness_note

    c = claim("x", "a claim", (True, "fine"), runs=pd.DataFrame({"steady": [True, False, False]}))
    assert c["evidence"] == "fine; 2 of 3 runs not steady by their time limit" and c["runs_scope"] == "claim"
    assert steadiness_note(c) == ""


def test_a_claim_on_runs_the_time_limit_stopped_says_so(tmp_path, capsys):
    # 0.05 s: both runs of Fig. S3 stop at their time limit, on (nearly) the starting shape
    out = tmp_path / "o"
    assert main(["reproduce", "s3", "--preset", "draft", "--set", "max_time_s=0.05", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    claims = json.loads((out / "claims.json").read_text())
    assert claims and all(c["runs_not_steady"] == c["runs"] == 2 and c["runs_scope"] == "figure" for c in claims)
    note = "of the figure's 2 runs, 2 not steady by their time limit (their last window stands in)"
    assert printed.count(note) == len(claims) and (out / "claims.md").read_text().count(note) == len(claims)


@pytest.mark.parametrize("matrix", [False, True])
def test_a_bad_scheduler_address_is_refused_before_the_out_folder_is_made(matrix, tmp_path, capsys):
    pytest.importorskip("distributed")
    (tmp_path / "m.toml").write_text("[a]\nsets = { protrusion_coefficient = 250.0 }\n")
    out = tmp_path / "o"
    more = ["--matrix", str(tmp_path / "m.toml")] if matrix else []
    assert main(["reproduce", "s3", "--preset", "draft", *more, "--scheduler", "BAD", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler 'BAD': expected tcp://HOST:PORT" in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("name, kind", [("cache", "folder"), ("s3.csv", "file")])
def test_an_entry_of_the_other_kind_is_refused_up_front_and_left_alone(name, kind, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["reproduce", "s3", "--preset", "draft", "--set", "max_time_s=0.05", "--out", str(out)]) == 0
    entry = out / name
    shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    if kind == "folder":  # a file where reproduce keeps its cache folder
        entry.write_text("mine\n")
    else:  # a folder where reproduce writes s3.csv
        entry.mkdir()
        (entry / "mine.txt").write_text("mine\n")
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    assert main(["reproduce", "s3", "--preset", "draft", "--set", "max_time_s=0.05", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"output {entry}: exists and is not a {kind}; expected the {kind}" in err[0], err
    assert (entry.read_text() if kind == "folder" else (entry / "mine.txt").read_text()) == "mine\n"
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before  # refused before any write


def test_s3_csv_prints_the_static_caps_zero_front_stress_as_0_0(tmp_path):
    import pandas as pd

    from cellwet.outputs import write_csv

    out = tmp_path / "o"
    assert main(["reproduce", "s3", "--preset", "draft", "--set", "max_time_s=0.05", "--out", str(out)]) == 0
    text = (out / "s3.csv").read_text()
    assert "-0.0" not in text
    assert pd.read_csv(out / "s3.csv")["lambda_beta_pN"].tolist() == [0.0, 0.0]
    # the shared CSV path: every float column, the caller's table unchanged
    df = pd.DataFrame({"x": [-0.0, -1.5, float("nan")], "n": [0, -0, 1], "s": ["-0.0", "a", "b"]})
    write_csv(tmp_path / "t.csv", df)
    assert (tmp_path / "t.csv").read_text() == "x,n,s\n0.0,0,-0.0\n-1.5,0,a\n,1,b\n"
    assert str(df["x"].iloc[0]) == "-0.0"
