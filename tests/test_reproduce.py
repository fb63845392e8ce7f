"""Claim logic on constructed data, and the sweep runner's cache and resume on tiny runs."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.paper import figures as F
from cellwet.sim.sweep import run_sweep, spec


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


def test_sweep_caches_and_resumes(tmp_path):
    specs = [spec("single_substrate", "draft", {"adhesion_pN": a}, adhesion_pN=a, max_time_s=2.0)
             for a in (10.0, 20.0)]
    r1 = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert [r["adhesion_pN"] for r in r1] == [10.0, 20.0]
    assert len(list(tmp_path.glob("*.json"))) == 2
    # a repeated sweep reads the cache: same numbers, no new files, no run
    r2 = run_sweep(specs, tmp_path, jobs=1, progress=False)
    assert [r["speed_um_per_s"] for r in r2] == [r["speed_um_per_s"] for r in r1]
    assert [r["wall_s"] for r in r2] == [r["wall_s"] for r in r1]
    # a different setting is a different run
    other = spec("single_substrate", "draft", {}, adhesion_pN=10.0, max_time_s=3.0)
    assert other.key() != specs[0].key()


def test_failed_runs_are_results_not_crashes(tmp_path):
    s = spec("single_substrate", "draft", {"case": "unstable"}, dt_s=2.0, max_time_s=50.0)
    r = run_sweep([s], tmp_path, progress=False)[0]
    assert "blew up" in r["error"] or "unstable" in r["error"]


def test_reproduce_refuses_unknown_figure(tmp_path):
    from cellwet.paper.reproduce import reproduce

    with pytest.raises(CellwetError, match="fig9"):
        reproduce(["fig9"], out=tmp_path / "x")


def test_sweep_on_a_dask_cluster_matches_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = [spec("static_wetting", "draft", {"a": a}, adhesion_pN=a, max_time_s=2.0) for a in (15.0, 25.0)]
    local = run_sweep(specs, tmp_path / "local", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = run_sweep(specs, tmp_path / "dask", progress=False, scheduler=client)
    for a, b in zip(local, remote):
        assert a["contact_angle_deg"] == pytest.approx(b["contact_angle_deg"], rel=1e-12)
    assert len(list((tmp_path / "dask").glob("*.json"))) == 2


def test_unreachable_scheduler_is_one_clear_error(tmp_path):
    pytest.importorskip("distributed")
    specs = [spec("static_wetting", "draft", {}, max_time_s=1.0)]
    with pytest.raises(CellwetError, match="--scheduler"):
        run_sweep(specs, tmp_path / "c", progress=False, scheduler="tcp://127.0.0.1:1")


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


def test_sweep_result_carries_the_eq6_prediction_and_contact_ratio(tmp_path):
    r = run_sweep([spec("chamber", "draft", {}, max_time_s=4.0)], tmp_path, progress=False)[0]
    assert r["lambda_beta_pN"] > 0 and r["predicted_speed_um_per_s"] > 0
    assert r["contact_ratio_bottom_over_top"] == pytest.approx(
        r["contact_length_bottom_um"] / r["contact_length_top_um"])


def test_stopped_runs_evidence_names_each_stopped_run():
    """The "all runs finished" claim lists which runs stopped and why, not empty messages."""
    import pandas as pd

    from cellwet.paper.reproduce import stopped_runs_evidence

    df = pd.DataFrame({"chamber_height_um": [4.0, 6.0, float("nan")], "adhesion_pN": [float("nan")] * 2 + [20.0],
                       "error": ["", "the cell split into 2 pieces at t = 231.5 s (step 23150); more", float("nan")]})
    text = stopped_runs_evidence(df, ["adhesion_pN", "chamber_height_um"])
    assert text == "1 of 3 runs stopped: chamber_height_um = 6: the cell split into 2 pieces at t = 231.5 s"
    assert len(stopped_runs_evidence(pd.concat([df] * 50), ["chamber_height_um"], max_chars=100)) == 100
