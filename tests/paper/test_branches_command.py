"""`cellwet branches`: every bad input one line and exit 2, before any run; the table's columns; where
the symmetric branch changes stability, located on a family whose growth rates are known."""

import math
from types import SimpleNamespace

import numpy as np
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
    (["--locate-tol-um", "-1"], "--locate-tol-um -1.0: expected a finite number >= 0"),
    (["--locate-tol-um", "nan"], "--locate-tol-um nan"),
    # values refused by the scene, before any run (they read as "no steady state at any height" once)
    (["--set", "nx=abc"], "numerics nx: expected an even integer >= 8, got 'abc'"),
    (["--set", "dt_s=0"], "numerics dt_s: expected a positive number"),
    (["--set", "friction_law=nosuch"], "friction_law"),
    (["--set", "nx=64", "--set", "nx=128"], "--set nx: given twice"),
    # the mirror-symmetric branches are those of equal faces, in the co-moving frame
    (["--set", "adhesion_top_pN=20"], "adhesion 30 pN at the bottom and 20 pN at the top"),
    (["--set", "adhesion_pN=10"], "adhesion 10 pN at the bottom and 30 pN at the top"),
    (["--set", "frame=lab"], "frame = 'lab'; the travelling-wave map runs in the co-moving frame"),
    (["--ds", "0.1"], "--ds 0.1: the step of --arclength"),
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


def test_a_chamber_of_equal_faces_other_than_30_pN_is_titled_by_its_adhesion(monkeypatch, tmp_path):
    import cellwet.paper.branches as pb
    from cellwet.cli import main

    monkeypatch.setattr(pb, "reading_branches", lambda name, sets, **kw: ([], {}, [f"{name}: nothing"], []))
    assert main(["branches", "--reading", "unit", "--set", "adhesion_pN=20", "--set", "adhesion_top_pN=20",
                 "--out", str(tmp_path / "o")]) == 1
    assert (tmp_path / "o" / "branches.md").read_text().startswith("# Chamber branches, 20/20 pN\n")


def test_the_table_names_its_units_and_its_checks():
    for col in ("h_um", "speed_um_per_s", "effective_height_um", "contact_bottom_um", "growth_rate_per_s",
                "odd_growth_rate_per_s", "stable", "verified", "power_multiplier", "pieces"):
        assert col in COLUMNS


def test_a_run_that_finds_no_state_says_so_and_exits_1(monkeypatch, capsys, tmp_path):
    import cellwet.paper.branches as pb
    from cellwet.cli import main

    monkeypatch.setattr(pb, "reading_branches",
                        lambda name, sets, **kw: ([], {}, [f"{name}: Newton found nothing"], []))
    assert main(["branches", "--reading", "unit", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "no steady state found at any height" in err
    out = tmp_path / "o"
    assert (out / "branches.csv").exists() and (out / "run.json").exists()
    assert not (out / "branches.png").exists() and not (out / "modes.npz").exists()
    assert "Newton found nothing" in (out / "branches.md").read_text()


class _FakeFamily:
    """A symmetric branch whose odd rate is 0.2 (h - 4.63) /s (a pitchfork at 4.63 um) and whose even
    rate is -0.05 /s everywhere: what locate_bifurcations sees of a ChamberFamily."""
    period_s = 5.0

    def settle_velocity(self, x, h_um):
        pass


def _fake_stability(h_um):
    rates = np.array([0.2 * (h_um - 4.63), -0.05])
    return SimpleNamespace(growth_rate_per_s=rates, mu=np.exp(rates * 5.0), odd_fraction=np.array([1.0, 0.0]),
                           modes=np.ones((2, 4, 4)))


def test_the_pitchfork_is_located_between_two_confirmed_heights(monkeypatch):
    import cellwet.paper.branches as pb
    import cellwet.sim.branches as sb

    monkeypatch.setattr(sb, "approach", lambda fam, h, **kw: np.full(16, h))
    monkeypatch.setattr(sb, "solve_at", lambda fam, x0, h: SimpleNamespace(lam=h, x=np.full(16, h)))
    monkeypatch.setattr(sb, "stability", lambda fam, x, h, count=4: _fake_stability(h))
    monkeypatch.setattr(sb, "image", lambda fam, x, h: None)  # the checks below are fakes: no base image
    monkeypatch.setattr(sb, "power_check", lambda fam, x, h, mode, g0=None: math.exp(0.2 * (h - 4.63) * 5.0))
    monkeypatch.setattr(sb, "odd_power_iteration", lambda fam, x, h, mode, g0=None: (1.0, 1.0))  # never settles
    hs = [4.0, 5.0, 6.0, 7.0]
    states = [(SimpleNamespace(lam=h, x=np.full(16, h)), _fake_stability(h)) for h in hs]
    rows = [{"h_um": h, "verified": True} for h in hs]
    notes = []
    bif = pb.locate_bifurcations(_FakeFamily(), rows, states, "unit", lam_tol_um=1e-3, notes=notes)
    assert len(bif) == 1
    b = bif[0]
    assert b["kind"] == "pitchfork" and b["mode"] == "odd" and b["located"]
    assert b["h_um"] == pytest.approx(4.63, abs=1e-3) and b["h_low_um"] <= 4.63 <= b["h_high_um"]
    assert 1 <= b["evaluations"] <= 3  # a linear rate: the secant lands on it at once
    assert set(b) == set(pb.BIFURCATION_COLUMNS)
    assert "pitchfork (odd mode) at h = 4.630 um" in notes[0]
    # every height unstable: nothing bracketed, and the notes say so
    notes = []
    assert pb.locate_bifurcations(_FakeFamily(), rows[1:], states[1:], "unit", lam_tol_um=1e-3, notes=notes) == []
    assert "no change of the symmetric state's stability bracketed" in notes[0]
    # a verdict the map did not confirm is no end of a bracket: 5 um unconfirmed -> bracket 4..6 um
    rows[1]["verified"] = False
    bif = pb.locate_bifurcations(_FakeFamily(), rows, states, "unit", lam_tol_um=0, notes=[])
    assert (bif[0]["h_low_um"], bif[0]["h_high_um"], bif[0]["located"]) == (4.0, 6.0, False)
    # ... unless the map's own power iteration on the odd part settled there: that decides the row
    rows[1].update(odd_multiplier_on_map=math.exp(0.2 * (5.0 - 4.63) * 5.0), odd_power_spread=0.0)
    bif = pb.locate_bifurcations(_FakeFamily(), rows, states, "unit", lam_tol_um=0, notes=[])
    assert (bif[0]["h_low_um"], bif[0]["h_high_um"]) == (4.0, 5.0)
    del rows[1]["odd_multiplier_on_map"], rows[1]["odd_power_spread"]
    # Arnoldi's odd multiplier not seen on the map: the odd part's power iteration on the map decides
    monkeypatch.setattr(sb, "power_check", lambda fam, x, h, mode, g0=None: 5.0)
    monkeypatch.setattr(sb, "odd_power_iteration",
                        lambda fam, x, h, mode, g0=None: (math.exp(0.2 * (h - 4.61) * 5.0), 1e-3))
    rows[1]["verified"] = True
    bif = pb.locate_bifurcations(_FakeFamily(), rows, states, "unit", lam_tol_um=1e-3, notes=[])
    assert bif[0]["located"] and bif[0]["h_um"] == pytest.approx(4.61, abs=2e-3)
    # ... and where that does not settle either, the search ends with the bracket it has
    monkeypatch.setattr(sb, "odd_power_iteration", lambda fam, x, h, mode, g0=None: (1.2, 0.3))
    bif = pb.locate_bifurcations(_FakeFamily(), rows, states, "unit", lam_tol_um=1e-3, notes=[])
    assert not bif[0]["located"] and "did not settle" in bif[0]["message"]
    assert (bif[0]["h_low_um"], bif[0]["h_high_um"]) == (4.0, 5.0)
