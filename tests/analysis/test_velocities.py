"""V_x from positions a lag apart (the paper's 45 s): the pairs a track with gaps has, their values,
and a track with two positions in one frame refused."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.analysis.tracking import velocities


def test_velocities_pair_each_frame_with_the_frame_one_lag_later_across_gaps():
    # segment 1 misses frame 3; rows unsorted; frame interval 15 s, lag 45 s = 3 frames
    t = pd.DataFrame({"segment": [1, 1, 1, 1, 1, 2, 2, 2, 2],
                      "frame": [4, 0, 1, 2, 6, 0, 1, 2, 3],
                      "x_um": [4.0, 0.0, 1.0, 2.0, 9.0, 10.0, 10.5, 11.0, 13.0],
                      "y_um": [0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 4.0]})
    v = velocities(t.copy(), lag_s=45.0, frame_interval_s=15.0)
    # of segment 1's frames 0, 1, 2, 4, 6 only frame 1 has its frame + 3 (4); of segment 2's, frame 0
    assert v[["segment", "frame"]].values.tolist() == [[1, 1], [2, 0]]
    assert v["t_s"].tolist() == [15.0, 0.0]
    assert np.allclose(v["vx_um_per_s"], [3.0 / 45, 3.0 / 45])
    assert np.allclose(v["vy_um_per_s"], [0.0, 4.0 / 45])
    assert np.allclose(v["speed_um_per_s"], [3.0 / 45, 5.0 / 45])


def test_velocities_of_tracks_too_short_for_the_lag_are_an_empty_table():
    t = pd.DataFrame({"segment": [1, 1], "frame": [0, 1], "x_um": [0.0, 1.0], "y_um": [0.0, 0.0]})
    v = velocities(t, lag_s=45.0, frame_interval_s=15.0)
    assert v.empty and list(v.columns) == ["segment", "frame", "t_s", "vx_um_per_s", "vy_um_per_s",
                                           "speed_um_per_s"]


def test_a_track_with_two_positions_in_one_frame_is_refused():
    t = pd.DataFrame({"segment": [1, 1, 1], "frame": [0, 0, 3], "x_um": [0.0, 1.0, 2.0], "y_um": [0.0] * 3})
    with pytest.raises(CellwetError, match="two positions in one frame"):
        velocities(t, lag_s=45.0, frame_interval_s=15.0)
