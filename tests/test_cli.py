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


# ------------------------------------------------------------------ --help and the command reference
def _commands(parser, name="cellwet"):
    import argparse

    yield name, parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, sp in a.choices.items():
                yield from _commands(sp, f"{name} {sub}")


def _help_of(parser, option: str) -> str:
    a = next(a for a in parser._actions if option in a.option_strings)
    return " ".join(parser._get_formatter()._expand_help(a).split())


def test_every_numeric_option_says_its_default_in_help():
    """Each option that takes a number (or has a default) says its default in --help; the flags
    and the required options need not."""
    import argparse

    from cellwet.cli import build_parser

    missing = []
    for name, p in _commands(build_parser()):
        for a in p._actions:
            if (not a.option_strings or a.nargs == 0 or a.required
                    or isinstance(a, (argparse._HelpAction, argparse._VersionAction))):
                continue
            numeric = isinstance(a.default, (int, float)) or getattr(a.type, "__name__", "") in ("float", "int",
                                                                                                 "parse")
            if (numeric or a.default is not None) and "default" not in _help_of(p, a.option_strings[-1]):
                missing.append(f"{name} {a.option_strings[-1]}")
    assert not missing, missing


def test_analysis_options_give_unit_and_default():
    from cellwet.cli import build_parser

    cmds = dict(_commands(build_parser()))
    for cmd in ("cellwet track", "cellwet segment"):
        assert "(default: dic)" in _help_of(cmds[cmd], "--modality")
        assert "in um (default: the file's metadata" in _help_of(cmds[cmd], "--pixel-size-um")
        assert "diameter in um" in _help_of(cmds[cmd], "--cell-diameter-um")
        assert "(default: 10)" in _help_of(cmds[cmd], "--cell-diameter-um")
    assert "in s (default: the file's metadata" in _help_of(cmds["cellwet track"], "--frame-interval-s")
    for cmd in ("cellwet analyze", "cellwet reproduce", "cellwet validate", "cellwet train-segmenter"):
        assert "default" in _help_of(cmds[cmd], "--jobs"), cmd


def test_analyze_help_lists_the_config_keys_not_a_repository_file(capsys):
    """An installed package has no analysis/README.md: analyze --help names every config key itself."""
    from cellwet.analysis.config import KEYS
    from cellwet.cli import main

    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    text = capsys.readouterr().out
    assert "analysis/README.md" not in text
    for table, keys in KEYS.items():
        for key in keys:
            assert f"  {key} = " in text, key
        if table:
            assert f"[dic.{table}]" in text


def test_the_command_reference_is_generated_from_the_parser():
    """docs/commands.md is the parser's reference: regenerate it after changing an option with
    the command in cellwet/report/commands.py's docstring."""
    from pathlib import Path

    from cellwet.cli import build_parser
    from cellwet.report.commands import command_reference

    page = Path(__file__).resolve().parents[1] / "docs" / "commands.md"
    want = command_reference(build_parser())
    assert page.read_text(encoding="utf-8") == want, (
        "docs/commands.md is out of date: python3 -c \"from cellwet.cli import build_parser; from "
        "cellwet.report.commands import write_reference; write_reference(build_parser(), 'docs/commands.md')\"")
    for cmd in ("track", "segment", "contact", "analyze", "train-segmenter", "theory point"):
        assert f"## `cellwet {cmd}`" in want
