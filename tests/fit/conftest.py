"""Synthetic analyses for the fit's tests: cells.csv drawn from the analytic forward model with
day-level noise (days are the replicates) and cell-level noise."""

import numpy as np
import pandas as pd
import pytest

from cellwet.fit.forward import analytic_forward

TRUTH = {"adhesion_pN[PDMS]": 30.0, "adhesion_pN[PEG]": 10.0, "adhesion_top_pN": 30.0}
HEIGHTS_UM = (5.0, 10.0)
COATINGS = ("PDMS", "PEG")

CONFIG = {
    "preset": "draft",
    "observables": ["vx_um_per_s", "contact_ratio_bottom_over_top"],
    "free": {"adhesion_pN[PDMS]": {"min": 10.0, "max": 50.0},
             "adhesion_pN[PEG]": {"min": 2.0, "max": 30.0},
             "adhesion_top_pN": {"min": 10.0, "max": 50.0}},
    "likelihood": {"model_relative_error": 0.0},
    "design": {"n_points": 30, "seed": 0},
    "sampler": {"n_walkers": 24, "n_steps": 1500, "burn": 500, "seed": 1},
}


def synthetic_cells(rng, *, n_days=4, cells_per_day=8, day_sd_rel=0.05, cell_sd_rel=0.2,
                    truth=TRUTH, forward=None) -> pd.DataFrame:
    """cells.csv rows: per condition and day a day factor (1 + day_sd_rel N), per cell a cell factor."""
    forward = forward or analytic_forward()
    rows = []
    for h in HEIGHTS_UM:
        for c in COATINGS:
            r = forward([dict(chamber_height_um=h, adhesion_pN=truth[f"adhesion_pN[{c}]"],
                              adhesion_top_pN=truth["adhesion_top_pN"])])[0]
            v, ratio = r["speed_um_per_s"], r["contact_length_bottom_um"] / r["contact_length_top_um"]
            for d in range(1, n_days + 1):
                fv, fr = 1 + day_sd_rel * rng.standard_normal(2)
                for k in range(cells_per_day):
                    rows.append(dict(day=d, chamber_height_um=h, bottom_coating=c, source="dic",
                                     vx_um_per_s=v * fv * (1 + cell_sd_rel * rng.standard_normal()),
                                     area_ratio_bottom_over_top=np.nan))
                for k in range(cells_per_day // 2):
                    rows.append(dict(day=d, chamber_height_um=h, bottom_coating=c, source="confocal",
                                     vx_um_per_s=np.nan,
                                     area_ratio_bottom_over_top=ratio * fr * (1 + 0.1 * rng.standard_normal())))
    return pd.DataFrame(rows)


@pytest.fixture
def analysis_dir(tmp_path):
    d = tmp_path / "analysis"
    d.mkdir()
    synthetic_cells(np.random.default_rng(7)).to_csv(d / "cells.csv", index=False)
    return d


@pytest.fixture
def fit_doc():
    """A FIT.toml document (dict) for the analytic model: a fresh copy per test."""
    import copy

    return copy.deepcopy(CONFIG)


@pytest.fixture
def truth():
    return dict(TRUTH)


@pytest.fixture
def make_cells():
    return synthetic_cells
