"""The command line: every bad input is one line and a non-zero exit, never a traceback or a NaN."""

import pytest


@pytest.mark.parametrize("cmd", [["analyze", "m.csv"], ["reproduce", "fig2"], ["validate"],
                                 ["bench", "--suite", "placement"]])
def test_jobs_below_one_is_refused_by_every_command(cmd, capsys, tmp_path):
    from cellwet.cli import main

    with pytest.raises(SystemExit) as e:
        main(cmd + ["--jobs", "0", "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "--jobs: expected an integer >= 1" in capsys.readouterr().err


def test_placement_refuses_an_unknown_preset_in_one_line(capsys, tmp_path):
    from cellwet.cli import main

    assert main(["bench", "--suite", "placement", "--presets", "standard,nonsense",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'nonsense' is neither a preset nor a variant" in err[0]
    assert not (tmp_path / "o").exists()
    # an empty list is not the default study; --presets where it means nothing is refused
    for argv, word in ((["--suite", "placement", "--presets", ""], "at least one"),
                       (["--suite", "rows", "--presets", ",,"], "at least one"),
                       (["--suite", "extremes", "--presets", "standard"], "only for --suite"),
                       (["--suite", "rows", "--scene", "chamber"], "one-substrate")):
        assert main(["bench", *argv, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0]
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, word", [
    (["theory", "two-rect", "--h1-um", "-4", "--h2-um", "8", "--beta", "0.5"], "h1_um"),
    (["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--beta", "-1"], "beta"),
    (["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--beta", "0.5",
      "--friction-Pa-s-per-um", "0"], "friction"),
    (["theory", "point", "--height-um", "4", "--viscosity-pN-s-per-um", "0"], "viscosity"),
    (["theory", "check", "--dx-um", "-1", "--out", "OUT"], "dx_um"),
    (["synth", "--seed", "-1", "--out", "OUT"], "--seed"),
])
def test_bad_model_input_is_one_line_not_a_nan(argv, word, capsys, tmp_path):
    """These once printed NaN or a speed for a negative height, or a raw exception name."""
    from cellwet.cli import main

    rc = main([str(tmp_path / "o") if a == "OUT" else a for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and word in err[0]
