"""The paper's figures: claim logic on constructed data, every figure's specs and claims, the theory
table and the stopped-runs evidence."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.paper import figures as F


def test_monotonic_within_scatter():
    assert F.monotonic([1, 2, 3], [0.1, 0.1, 0.1], increasing=True)[0]
    # a wrong-way step inside the scatter is tolerated, the overall rise must exceed it
    assert F.monotonic([1, 0.95, 3], [0.1, 0.1, 0.1], increasing=True)[0]
    assert not F.monotonic([1, 0.5, 3], [0.1, 0.1, 0.1], increasing=True)[0]
    assert not F.monotonic([1, 1.05, 1.1], [0.1, 0.1, 0.1], increasing=True)[0]  # flat within scatter
    assert F.monotonic([3, 2, 1], [0, 0, 0], increasing=False)[0]
    assert not F.monotonic([1, np.nan], [0, 0], increasing=True)[0]


def test_extremum_and_constant():
    assert F.extremum_at(np.array([10, 20, 30, 40]), [3, 2, 1, 2], 30, kind="min")[0]
    assert not F.extremum_at(np.array([10, 20, 30, 40]), [3, 2, 1, 0], 30, kind="min")[0]
    assert F.interior_max(np.array([1, 2, 3]), [1, 3, 2])[0]
    assert not F.interior_max(np.array([1, 2, 3]), [1, 2, 3])[0]
    assert F.nearly_constant([1.0, 1.05, 0.97], 0.15)[0]
    assert not F.nearly_constant([1.0, 1.5], 0.15)[0]


def test_fig3_claims_on_constructed_table():
    df = pd.DataFrame({"panel": ["ab"] * 3 + ["cd"] * 4,
                       "chamber_height_um": [4, 6, 8, 6, 6, 6, 6],
                       "adhesion_pN": [30, 30, 30, 10, 20, 30, 40],
                       "speed_um_per_s": [0.3, 0.2, 0.1, 0.3, 0.25, 0.2, 0.26],
                       "effective_height_um": [3.5, 5.0, 6.5, 4.0, 4.5, 5.0, 4.6],
                       "speed_scatter_um_per_s": [0.001] * 7})
    res = {c["id"]: c["holds"] for c in F.fig3_claims(df)}
    assert res == {"fig3ab-speed": True, "fig3ab-heff": True, "fig3cd-heff-peak": True, "fig3cd-speed-min": True}
    df.loc[df.panel == "cd", "effective_height_um"] = [5.5, 4.5, 5.0, 4.6]
    assert not {c["id"]: c["holds"] for c in F.fig3_claims(df)}["fig3cd-heff-peak"]


def test_every_figure_has_specs_and_claims():
    for name, fig in F.FIGURES.items():
        specs = fig.specs("draft")
        assert specs, name
        assert all(len(s.key()) == 20 for s in specs)
    # the same resolved run is one cache entry, however it was written
    f3 = F.FIGURES["fig3"].specs("draft")
    ab6 = next(s for s in f3 if dict(s.labels) == {"panel": "ab", "chamber_height_um": 6.0})
    cd30 = next(s for s in f3 if dict(s.labels) == {"panel": "cd", "adhesion_pN": 30.0})
    assert ab6.key() == cd30.key()


def test_reproduce_refuses_unknown_figure(tmp_path):
    from cellwet.paper.reproduce import reproduce

    with pytest.raises(CellwetError, match="fig9"):
        reproduce(["fig9"], out=tmp_path / "x")


def test_theory_table_pairs_each_run_with_its_prediction():
    from cellwet.paper.reproduce import theory_table

    fig2 = pd.DataFrame({"adhesion_pN": [10.0, 20.0], "effective_height_um": [4.0, 3.8],
                         "lambda_beta_pN": [300.0, 320.0], "speed_um_per_s": [0.1, 0.2],
                         "predicted_speed_um_per_s": [0.2, 0.2]})
    fig3 = pd.DataFrame({"panel": ["ab"], "chamber_height_um": [6.0], "effective_height_um": [3.5],
                         "lambda_beta_pN": [600.0], "speed_um_per_s": [0.3],
                         "predicted_speed_um_per_s": [0.4]})
    t = theory_table({"fig2": fig2, "fig3": fig3, "s2": fig2})
    assert list(t.figure) == ["fig2", "fig2", "fig3ab"]
    assert t.ratio_simulated_over_predicted.tolist() == pytest.approx([0.5, 1.0, 0.75])


def test_stopped_runs_evidence_names_each_stopped_run():
    """The "all runs finished" claim lists which runs stopped and why, not empty messages."""
    import pandas as pd

    from cellwet.paper.reproduce import stopped_runs_evidence

    df = pd.DataFrame({"chamber_height_um": [4.0, 6.0, float("nan")], "adhesion_pN": [float("nan")] * 2 + [20.0],
                       "error": ["", "the cell split into 2 pieces at t = 231.5 s (step 23150); more", float("nan")]})
    text = stopped_runs_evidence(df, ["adhesion_pN", "chamber_height_um"])
    assert text == "1 of 3 runs stopped: chamber_height_um = 6: the cell split into 2 pieces at t = 231.5 s"
    assert len(stopped_runs_evidence(pd.concat([df] * 50), ["chamber_height_um"], max_chars=100)) == 100


def test_reproduce_runs_every_figure_in_one_sweep_and_splits_the_tables_back(tmp_path, monkeypatch):
    """One sweep over Figs. 2 and S2 (one queue, the costliest run first); a run the two share
    (A = 10 and 30 pN at the default damping) is one key; each table gets its own runs' labels; a
    claim on runs not steady by their limit says so."""
    from cellwet.paper import reproduce as R

    calls = []

    def fake_sweep(specs, cache, *, jobs, scheduler, continuation=False):
        assert continuation is False  # off unless asked for
        calls.append(specs)
        out = []
        for s in specs:
            sets = dict(s.sets)
            a, xd = sets["adhesion_pN"], sets.get("damping_Pa_s_per_um", 0.05)
            out.append({"speed_um_per_s": 0.1 + a / 1000 - xd / 10, "effective_height_um": 5.0 - a / 20,
                        "speed_scatter_um_per_s": 1e-4, "steady": a != 30.0, "error": "", "wall_s": 1.0,
                        **dict(s.labels)})
        return out

    monkeypatch.setattr(R, "run_sweep", fake_sweep)
    res = R.reproduce(["fig2", "s2"], out=tmp_path / "r", preset="draft")
    assert len(calls) == 1 and len(calls[0]) == 4 + 6
    assert len({s.key() for s in calls[0]}) == 8  # fig2's 10 and 30 pN runs are S2's at xi_d = 0.05
    # four times the scene's 300 s: the 30 pN cell without damping settles into its limit cycle at 1010 s
    assert {dict(s.sets)["max_time_s"] for s in calls[0]} == {1200.0}
    fig2 = pd.read_csv(tmp_path / "r" / "fig2.csv")
    s2 = pd.read_csv(tmp_path / "r" / "s2.csv")
    assert fig2.adhesion_pN.tolist() == [10.0, 20.0, 30.0, 40.0] and "damping_Pa_s_per_um" not in fig2
    assert s2.damping_Pa_s_per_um.tolist() == [0.0, 0.05, 0.5] * 2
    claims = {c["id"]: c for c in res["claims"]}
    assert claims["fig2-speed-rises"]["holds"]
    assert claims["fig2-speed-rises"]["evidence"].endswith("; 1 of 4 runs not steady by their time limit")
    assert "not steady" not in claims["s2-damping-A10"]["evidence"]
    assert claims["s2-damping-A30"]["evidence"].endswith("; 3 of 3 runs not steady by their time limit")
