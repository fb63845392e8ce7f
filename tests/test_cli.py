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


def test_two_rect_prints_the_theory_functions_speeds(capsys):
    from cellwet.cli import main
    from cellwet.theory.two_rectangles import two_rectangle_speeds

    assert main(["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--beta", "0.5"]) == 0
    out = capsys.readouterr().out
    v = two_rectangle_speeds(h1_um=4.0, h2_um=8.0, beta=0.5, length_um=10.0, band_width_um=1.0,
                             stress_pN_per_um=250.0, viscosity_pN_s_per_um=100.0, friction_Pa_s_per_um=5.0)
    assert (f"v_c = {v['s14_corrected_um_per_s']:.5g} um/s (S14 corrected), "
            f"{v['s14_as_printed_um_per_s']:.5g} (S14 as printed), "
            f"{v['s15_large_alpha_um_per_s']:.5g} (S15 large-alpha)") in out


@pytest.mark.parametrize("option, text, expected", [
    ("--pixel-size-um", "inf", "a finite positive number"), ("--pixel-size-um", "0", "a finite positive number"),
    ("--channel", "1.5", "an integer >= 0"), ("--channel", "-1", "an integer >= 0"),
    ("--jobs", "x", "an integer >= 1"),
])
def test_number_options_are_refused_in_one_line_naming_the_option(option, text, expected, capsys, tmp_path):
    from cellwet.cli import main

    with pytest.raises(SystemExit) as e:
        main(["track" if option != "--jobs" else "analyze", "m.tif", option, text, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1
    assert f"argument {option}: expected {expected}, got {text!r}" in err[0]


def test_simulate_help_names_every_numerics_preset():
    """`simulate --help` lists the presets without importing the numerics; the list is the simulator's."""
    from cellwet.cli import PRESET_NAMES
    from cellwet.sim.params import PRESETS

    assert sorted(PRESET_NAMES) == sorted(PRESETS)


def test_contact_footprint_edge_choices_are_the_analysis_ones():
    """`contact --footprint-edge` offers the edges the analysis has, its default first."""
    from cellwet.analysis.contact import DEFAULT_FOOTPRINT_EDGE, FOOTPRINT_EDGES
    from cellwet.cli import FOOTPRINT_EDGES as CLI_EDGES

    assert CLI_EDGES == FOOTPRINT_EDGES and CLI_EDGES[0] == DEFAULT_FOOTPRINT_EDGE
