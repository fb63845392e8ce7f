import pytest

from cellwet import CellwetError
from cellwet.sim.model import CellModel
from cellwet.sim.params import Numerics, PhysicalParams, preset
from cellwet.sim.scene import build_scene, parse_sets


def test_table_s1_defaults():
    p = PhysicalParams()
    assert (p.tension_pN, p.interface_width_um, p.area_um2, p.viscosity_pN_s_per_um) == (20, 2, 120, 100)
    assert p.friction_Pa_s_per_um == 5 and p.repulsion_pN_per_um == 5000


@pytest.mark.parametrize("kw, word", [
    (dict(viscosity_pN_s_per_um=-1.0), "viscosity_pN_s_per_um"),
    (dict(tension_pN=0.0), "tension_pN"),
    (dict(adhesion_top_pN=30.0), "chamber_height_um"),
    (dict(adhesion_top_pN=30.0, chamber_height_um=2.5), "chamber_height_um"),
    (dict(friction_law="quadratic"), "friction_law"),
    (dict(polarity=2), "polarity"),
])
def test_bad_physical_parameters_are_refused(kw, word):
    with pytest.raises(CellwetError, match=word):
        PhysicalParams(**kw)


def test_interface_narrower_than_two_cells_is_refused():
    with pytest.raises(CellwetError, match="interface_width_um"):
        CellModel(PhysicalParams(interface_width_um=0.5), preset("draft"))


def test_cell_that_does_not_fit_is_refused():
    with pytest.raises(CellwetError, match="area_um2|does not fit"):
        CellModel(PhysicalParams(area_um2=2000.0), preset("draft"))


def test_unknown_set_key_is_refused():
    with pytest.raises(CellwetError, match="unknown key"):
        parse_sets(["adhesion=20"])
    with pytest.raises(CellwetError, match="KEY=VALUE"):
        parse_sets(["adhesion_pN"])


def test_numerics_validation():
    with pytest.raises(CellwetError, match="nx"):
        Numerics(nx=31)
    with pytest.raises(CellwetError, match="dt_s"):
        Numerics(dt_s=-1.0)
    with pytest.raises(CellwetError, match="preset"):
        preset("fast")
    with pytest.raises(CellwetError, match="numerics frame: expected one of"):
        Numerics(frame="moving")
    with pytest.raises(CellwetError, match="frame_velocity_um_per_s = 0.2: expected 0 unless frame = constant"):
        Numerics(frame_velocity_um_per_s=0.2)
    assert Numerics(frame="constant", frame_velocity_um_per_s=0.2).frame_velocity_um_per_s == 0.2
    with pytest.raises(CellwetError, match="frame_velocity_um_per_s: expected a number"):
        Numerics(frame="constant", frame_velocity_um_per_s="abc")


def test_scene_overrides_and_box_sizing():
    sc = build_scene("chamber", preset_name="draft", sets=parse_sets(["chamber_height_um=8", "grid=64,32"]))
    assert sc.params.chamber_height_um == 8.0
    assert sc.numerics.nx == 64
    sc = build_scene("chamber", preset_name="standard")
    # the box follows the chamber at the preset's spacing
    assert sc.numerics.domain_y_um >= 6.0 + 2 * sc.numerics.substrate_thickness_um
    assert abs(sc.numerics.dy_um - preset("standard").dy_um) < 1e-12
