"""``cellwet theory check`` as files: the table, its plot and run.json in a claimed folder."""

import json

import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.paper import check2d


def test_theory_check_writes_its_table_plot_and_provenance(tmp_path, monkeypatch):
    calls = []

    def fake_table(*, dx_um):  # the 2D solves themselves: test_theory_check2d.py
        calls.append(dx_um)
        return pd.DataFrame({"case": ["band_2um"], "height_um": [4.0], "v_2d_um_per_s": [0.33],
                             "v_theory_um_per_s": [0.31], "ratio_2d_over_theory": [1.06]})

    monkeypatch.setattr(check2d, "check_table", fake_table)
    df = check2d.write_check(tmp_path / "th", dx_um=0.5)
    assert calls == [0.5] and list(df.case) == ["band_2um"]
    assert pd.read_csv(tmp_path / "th" / "theory_check.csv").height_um.tolist() == [4.0]
    assert (tmp_path / "th" / "theory_check.png").stat().st_size > 0
    assert json.loads((tmp_path / "th" / "run.json").read_text())["dx_um"] == 0.5
    with pytest.raises(CellwetError, match="not empty"):
        check2d.write_check(tmp_path / "th", dx_um=0.5)
