"""`cellwet branches`: every bad input one line and exit 2, before any run; the table's columns."""

import pytest

from cellwet.paper.branches import COLUMNS


@pytest.mark.parametrize("argv, text", [
    (["--reading", "nope"], "--reading nope: not a shipped reading"),
    (["--h-um", "6"], "at least two distinct heights"),
    (["--h-um", "6", "--h-um", "6"], "at least two distinct heights"),
    (["--h-um", "1"], "--h-um"),
    (["--preset", "fast"], "--preset fast: not a preset"),
    (["--preset", "paper"], "lab frame"),
    (["--set", "ny=40"], "--set ny: branches sets the chamber height"),
    (["--set", "face_sweep_period_s=10"], "--set face_sweep_period_s"),
    (["--set", "bogus=1"], "--set bogus: unknown key"),
])
def test_bad_branches_options_are_one_line_and_exit_2(argv, text, capsys, tmp_path):
    from cellwet.cli import main

    try:
        code = main(["branches", *argv, "--out", str(tmp_path / "o")])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) <= 2 and text in err[-1]
    assert not (tmp_path / "o").exists()


def test_the_table_names_its_units_and_its_checks():
    for col in ("h_um", "speed_um_per_s", "effective_height_um", "contact_bottom_um", "growth_rate_per_s",
                "odd_growth_rate_per_s", "stable", "verified", "power_multiplier", "pieces"):
        assert col in COLUMNS


def test_a_run_that_finds_no_state_says_so_and_exits_1(monkeypatch, capsys, tmp_path):
    import cellwet.paper.branches as pb
    from cellwet.cli import main

    monkeypatch.setattr(pb, "reading_branches", lambda name, sets, **kw: ([], {}, [f"{name}: Newton found nothing"]))
    assert main(["branches", "--reading", "unit", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "no steady state found at any height" in err
    out = tmp_path / "o"
    assert (out / "branches.csv").exists() and (out / "run.json").exists()
    assert not (out / "branches.png").exists() and not (out / "modes.npz").exists()
    assert "Newton found nothing" in (out / "branches.md").read_text()
