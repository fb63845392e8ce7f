"""The synthetic experiment's model stage: quantised values, the cross-section from an outline, the
committed table, and a condition that `cellwet simulate` reproduces."""

import json
from dataclasses import replace

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.cli import main
from cellwet.synth.model_stage import (BUNDLED_TABLE, PROFILE_X_UM, PROFILE_Z_UM, cross_section, model_specs,
                                       quantise, read_table, run_model_stage, table_differences, write_table)


def test_quantise_to_digits_and_steps():
    assert quantise(0.123456, digits=4) == 0.1235 and quantise(1234.5678, digits=4) == 1235.0
    assert quantise(3.14159, step=0.01) == 3.14 and quantise(None, step=0.01) is None
    assert quantise(0.0, digits=4) == 0.0


def test_cross_section_of_a_rectangle_between_two_faces():
    """A 10 x 6 um rectangle standing from y = 1 to 7 between faces at y = 2 and 6: H = 4 um over
    10 um, every section up to the top face 10 um long, none above it."""
    rect = np.array([[5.0, 1.0], [15.0, 1.0], [15.0, 7.0], [5.0, 7.0]])
    sec = cross_section(rect, bottom_y_um=2.0, top_y_um=6.0)
    h = np.array(sec["thickness_um"])
    x = np.array(PROFILE_X_UM)
    assert np.allclose(h[np.abs(x) < 4.8], 4.0) and np.all(h[np.abs(x) > 5.2] == 0)
    z, ell = np.array(PROFILE_Z_UM), np.array(sec["section_length_um"])
    assert np.allclose(ell[z <= 3.9], 10.0, atol=0.06) and np.all(ell[z > 4.1] == 0)
    assert sec["area_um2"] == pytest.approx(40.0, rel=0.01)


def test_committed_table_round_trips_and_differences_are_named(tmp_path):
    conds = read_table(BUNDLED_TABLE)
    assert {(c.chamber_height_um, c.bottom_coating) for c in conds} == {
        (h, c) for h in (5.0, 7.0, 10.0) for c in ("PDMS", "PEG")}
    write_table(tmp_path / "t.json", conds)
    assert read_table(tmp_path / "t.json") == conds and table_differences(conds, conds) == []
    other = [replace(conds[0], speed_um_per_s=conds[0].speed_um_per_s + 1e-3)] + conds[1:]
    diff = table_differences(other, conds)
    assert len(diff) == 1 and "speed_um_per_s" in diff[0]
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(CellwetError, match="bad.json: expected a model-condition table"):
        read_table(tmp_path / "bad.json")


def test_model_condition_is_what_cellwet_simulate_gives(tmp_path, capsys):
    """One draft 2 s chamber run through the model stage; its cache key is its spec's, and
    `cellwet simulate chamber --preset draft --set ...` with the condition's columns gives the same
    speed (quantised to 4 digits)."""
    (c,), (r,) = run_model_stage((10.0,), ("PEG",), preset="draft", cache_dir=tmp_path / "cache",
                                 max_time_s=2.0, progress=False)
    assert c.cache_key == model_specs((10.0,), ("PEG",), preset="draft", max_time_s=2.0)[0].key()
    assert (tmp_path / "cache" / f"{c.cache_key}.json").is_file()
    assert (c.adhesion_bottom_pN, c.adhesion_top_pN, c.preset) == (10.0, 30.0, "draft")
    assert main(["simulate", "chamber", "--preset", c.preset, "--set", f"chamber_height_um={c.chamber_height_um:g}",
                 "--set", f"adhesion_pN={c.adhesion_bottom_pN:g}", "--set", f"adhesion_top_pN={c.adhesion_top_pN:g}",
                 "--set", "max_time_s=2", "--quiet", "--out", str(tmp_path / "run")]) == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert quantise(s["speed_um_per_s"], digits=4) == c.speed_um_per_s
    assert quantise(s["contact_length_top_um"], step=0.01) == c.contact_length_top_um
    assert max(c.thickness_um) <= c.chamber_height_um + 0.05 and c.section_length_um[0] > 0


def test_a_bad_model_stage_cache_entry_is_named_and_recomputed(tmp_path, capsys):
    """The fuzz finding: a `synth --cache` entry `{}` crashed (KeyError 'params'); an edited speed
    in a valid entry was rendered. Both are named on stderr and recomputed to the fresh condition."""
    kw = dict(preset="draft", cache_dir=tmp_path / "cache", max_time_s=2.0)
    (c,), _ = run_model_stage((7.0,), ("PDMS",), progress=False, **kw)
    f = tmp_path / "cache" / f"{c.cache_key}.json"
    good = json.loads(f.read_text())
    capsys.readouterr()
    for text, why in (("{}", "no checksum"),
                      (json.dumps(dict(good, speed_um_per_s=9.0)), "its checksum does not match")):
        f.write_text(text)
        (again,), _ = run_model_stage((7.0,), ("PDMS",), progress=False, **kw)
        err = capsys.readouterr().err
        assert f"cache file {f} is not a valid entry: {why}" in err and "recomputed" in err
        assert again == c
