"""Morris screening (numpy): the design's shape, the elementary effects of a known function, runs
without a value left out and counted; the GP emulator of chamber runs used by the coverage study."""

import numpy as np
import pandas as pd

from cellwet.fit.forward import analytic_forward, design_runs, surrogate_forward
from cellwet.fit.screening import morris_screening, morris_trajectories

RANGES = {"adhesion_pN": (10.0, 50.0), "adhesion_top_pN": (10.0, 50.0), "tension_pN": (10.0, 40.0)}


def test_the_trajectories_move_one_parameter_by_delta_per_step():
    pts, moved = morris_trajectories(4, 5, n_levels=4, rng=np.random.default_rng(0))
    assert pts.shape == (5, 5, 4) and moved.shape == (5, 4)
    assert pts.min() >= 0 and pts.max() <= 1 + 1e-12
    steps = np.diff(pts, axis=1)
    for t in range(5):
        assert sorted(moved[t]) == [0, 1, 2, 3]  # each parameter moves once
        for j in range(4):
            nz = np.flatnonzero(np.abs(steps[t, j]) > 1e-12)
            assert list(nz) == [moved[t, j]] and np.isclose(abs(steps[t, j, nz[0]]), 2 / 3)


def _linear(points):
    # speed = 0.01 A - 0.002 A_top (tension has no effect); ratio = A / A_top
    return [dict(speed_um_per_s=1.0 + 0.01 * p["adhesion_pN"] - 0.002 * p["adhesion_top_pN"],
                 contact_length_bottom_um=p["adhesion_pN"], contact_length_top_um=p["adhesion_top_pN"],
                 steady=p["tension_pN"] < 39.0 or p["chamber_height_um"] != 10.0, error="")
            for p in points]


def test_the_elementary_effects_of_a_linear_model():
    res = morris_screening(_linear, ranges=RANGES, heights_um=(5.0, 10.0), n_trajectories=6,
                           rng=np.random.default_rng(1))
    assert res["n_runs"] == 6 * 4 * 2
    t = res["table"].set_index(["chamber_height_um", "observable", "parameter"]).sort_index()
    v = t.loc[(5.0, "speed_um_per_s")]
    # EE per full range: 0.01 * 40 and -0.002 * 40; tension none
    assert np.isclose(v.loc["adhesion_pN", "mu_star"], 0.4) and np.isclose(v.loc["adhesion_pN", "sigma"], 0.0)
    assert np.isclose(v.loc["adhesion_top_pN", "mu"], -0.08) and v.loc["tension_pN", "mu_star"] == 0.0
    assert list(v.sort_values("rank").index) == ["adhesion_pN", "adhesion_top_pN", "tension_pN"]
    # at 10 um the runs at tension 40 are not steady: no value, their effects left out and counted
    w = t.loc[(10.0, "speed_um_per_s")]
    assert res["n_runs_without_value"] > 0 and (w["n_effects"] < 6).any()
    assert np.isclose(w.loc["adhesion_pN", "mu_star"], 0.4)


def test_the_emulator_of_runs_reproduces_them():
    truth = analytic_forward()
    a = np.linspace(4.0, 50.0, 12)
    pts = [dict(chamber_height_um=h, adhesion_pN=x, adhesion_top_pN=30.0) for h in (5.0,) for x in a]
    runs = pd.DataFrame([{**p, "speed_um_per_s": r["speed_um_per_s"], "status": "used",
                          "contact_ratio_bottom_over_top": r["contact_length_bottom_um"] / r["contact_length_top_um"]}
                         for p, r in zip(pts, truth(pts))])
    em = surrogate_forward(runs, rng=np.random.default_rng(0))
    q = [dict(chamber_height_um=5.0, adhesion_pN=17.0, adhesion_top_pN=30.0)]
    got, want = em(q)[0], truth(q)[0]
    assert np.isclose(got["speed_um_per_s"], want["speed_um_per_s"], rtol=1e-3)
    assert np.isclose(got["contact_length_bottom_um"] / got["contact_length_top_um"],
                      want["contact_length_bottom_um"] / want["contact_length_top_um"], rtol=1e-2)
    design = pd.DataFrame(dict(bottom_coating=["PDMS", "PEG"], **{"adhesion_pN[PDMS]": [30.0, 30.0],
                                                                  "adhesion_pN[PEG]": [10.0, 10.0]}))
    assert design_runs(design)["adhesion_pN"].tolist() == [30.0, 10.0]
