"""Model predictions for a synthetic experiment's conditions (one short chamber run each)."""

import pytest

from cellwet import CellwetError


def test_chamber_predictions_give_coating_and_height_effects(tmp_path):
    from cellwet.workflows.predictions import chamber_predictions

    pred, runs = chamber_predictions([5.0, 10.0], ["PDMS", "PEG"], cache_dir=tmp_path, max_time_s=15.0)
    assert len(pred) == 4 and (pred.error == "").all()
    p = pred.set_index(["chamber_height_um", "bottom_coating"])
    # a lower chamber is faster; a PEG bottom gives less bottom contact than the PDMS top
    assert p.loc[(5.0, "PDMS"), "speed_um_per_s"] > p.loc[(10.0, "PDMS"), "speed_um_per_s"]
    assert p.loc[(5.0, "PEG"), "contact_ratio_bottom_over_top"] < p.loc[(5.0, "PDMS"), "contact_ratio_bottom_over_top"]
    with pytest.raises(CellwetError, match="bottom_coating"):
        chamber_predictions([5.0], ["glass"], cache_dir=tmp_path)
