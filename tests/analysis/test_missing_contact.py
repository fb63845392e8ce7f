"""A confocal pair where one face shows no cell (a model cell that left that face) is a valid
measurement: a contact area of zero, ratio 0 (or undefined, NaN, for the inverse), never one
image-sized object or a traceback."""

import numpy as np
import pandas as pd

from cellwet.analysis.contact import contact_areas, contact_labels
from cellwet.analysis.pipeline import average_over_time_points
from cellwet.stats import summarize_conditions
from cellwet.synth.experiment import render_footprints

PX = 0.25
CELLS = [(15.0, 10.0, 12.0, 8.0, 0.1), (45.0, 12.0, 15.0, 9.0, 0.0)]  # x, y, length, width, angle (um)


def _slice(rng, lengths):
    return render_footprints((100, 260), [(x, y, ln, w, a) for (x, y, _, w, a), ln in zip(CELLS, lengths)],
                             pixel_size_um=PX, rng=rng)


def test_a_noise_only_slice_has_no_cell(rng):
    """One noise pixel 7 sigma high is a seed; binarised at 0.3 of its value (inside the noise)
    it made about 90% of the slice one object before the noise floor."""
    img = _slice(rng, [0.0, 0.0]).astype(float)
    img[50, 130] += 7 * np.sqrt(100 + 10 ** 2)
    assert contact_labels(img.astype(np.uint16), pixel_size_um=PX).max() == 0


def test_no_bottom_contact_is_a_zero_area_and_ratio_zero(rng):
    rows = [contact_areas(_slice(rng, [12.0, 15.0]), _slice(rng, [0.0, 0.0]), pixel_size_um=PX)
            .assign(time_point=t) for t in range(3)]
    pairs = pd.concat(rows, ignore_index=True)
    assert len(pairs) == 6 and (pairs.area_bottom_um2 == 0).all() and (pairs.label_bottom == 0).all()
    assert (pairs.area_ratio_bottom_over_top == 0).all() and pairs.area_ratio_top_over_bottom.isna().all()
    np.testing.assert_allclose(pairs.sort_values(["time_point", "x_um"]).area_top_um2,
                               np.tile([np.pi / 4 * 12 * 8, np.pi / 4 * 15 * 9], 3), rtol=0.3)
    cells = average_over_time_points(pairs)
    assert len(cells) == 2 and (cells.n_time_points == 3).all() and (cells.area_ratio_bottom_over_top == 0).all()


def test_no_top_contact_has_an_undefined_ratio(rng):
    pairs = contact_areas(_slice(rng, [0.0, 0.0]), _slice(rng, [12.0, 15.0]), pixel_size_um=PX)
    assert len(pairs) == 2 and (pairs.area_top_um2 == 0).all()
    assert pairs.area_ratio_bottom_over_top.isna().all() and (pairs.area_ratio_top_over_bottom == 0).all()


def test_an_empty_time_point_does_not_break_the_average(rng):
    """A time point with no cell on either face gives no row; the others still average."""
    empty = contact_areas(_slice(rng, [0.0, 0.0]), _slice(rng, [0.0, 0.0]), pixel_size_um=PX)
    full = contact_areas(_slice(rng, [12.0, 15.0]), _slice(rng, [6.0, 7.5]), pixel_size_um=PX)
    assert len(empty) == 0
    cells = average_over_time_points(pd.concat([full.assign(time_point=0), empty.assign(time_point=1)],
                                               ignore_index=True))
    assert len(cells) == 2 and cells.area_ratio_bottom_over_top.between(0.4, 0.65).all()  # lengths halved


def test_conditions_of_contact_cells_only_keep_the_speed_columns():
    """No tracked cell (a one-day, one-condition experiment whose DIC cells all failed the
    filters): conditions.csv still has the speed columns (NaN), beside the area ratio."""
    cells = pd.DataFrame({"chamber_height_um": [10.0] * 3, "bottom_coating": ["PEG"] * 3,
                          "chamber_length_um": [np.nan] * 3, "day": [1] * 3,
                          "vx_um_per_s": [np.nan] * 3, "area_ratio_bottom_over_top": [0.0, 0.1, 0.2]})
    c = summarize_conditions(cells)
    assert len(c) == 1 and c.mean_vx_um_per_s.isna().all() and c.median_area_ratio_bottom_over_top.iloc[0] == 0.1
