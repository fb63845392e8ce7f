"""The contact footprint's edge in a membrane-marker slice: the paper's threshold, the rim's ridge
and the membrane located by a fit of the edge's profile (the default), on profiles and rendered
footprints with known areas."""

import json
import logging

import numpy as np
import pandas as pd
import pytest
from scipy import ndimage as ndi

from cellwet import CellwetError
from cellwet.analysis import contact
from cellwet.analysis.contact import contact_labels, fit_edge_depth, membrane_edge_profile
from cellwet.synth.experiment import render_footprints

PX = 0.25
CELLS = [(15.0, 12.0, 6.0, 9.0, 0.2), (40.0, 12.0, 12.0, 9.0, -0.1), (70.0, 12.0, 20.0, 9.0, 0.0)]


class Warnings:
    """The warnings of cellwet.analysis.contact inside the block (cellwet's CLI logger does not
    propagate, cellwet.progress, and an earlier test's -q may have raised its level)."""

    def __enter__(self):
        self.log = logging.getLogger("cellwet.analysis.contact")
        self.seen, self.level = [], self.log.level
        self.handler = logging.Handler(logging.WARNING)
        self.handler.emit = lambda record: self.seen.append(record.getMessage())
        self.log.addHandler(self.handler)
        self.log.setLevel(logging.WARNING)
        return self.seen

    def __exit__(self, *exc):
        self.log.removeHandler(self.handler)
        self.log.setLevel(self.level)


def area_errors(lab, cells):
    """Each footprint's area / the drawn ellipse's - 1, in the order of ``cells`` (by x)."""
    true = np.array([np.pi / 4 * c[2] * c[3] for c in cells])
    n = len(cells)
    areas = np.array([(lab == j).sum() * PX ** 2 for j in range(1, n + 1)])
    order = np.argsort([np.argwhere(lab == j)[:, 1].mean() for j in range(1, n + 1)])
    return areas[order] / true - 1


def test_membrane_edge_fit_finds_the_membrane_of_a_noisy_profile(rng):
    """A blurred filled plane (F = 750 counts, sigma = 0.3 um) ending at t_e = 0.37 um under a rim
    (M = 1000, s = 0.41 um) on a background of 100, sampled every 0.05 um with noise of 30 counts:
    the fitted edge is within 0.02 um of t_e, where the rim's ridge is 0.1-0.2 um inward."""
    t = np.repeat(np.arange(-2.0, 2.0, 0.05), 8)
    clean = membrane_edge_profile(t, background=100, fill=750, rim=1000, edge_depth_um=0.37,
                                  blur_um=0.3, rim_um=0.41)
    y = clean + rng.normal(0, 30, t.size)
    te = fit_edge_depth(t, y, search_um=2.0, bin_um=0.05, noise=30.0)
    assert abs(te - 0.37) < 0.02
    ridge = t[np.argmax(clean)]
    assert 0.1 < ridge - 0.37 < 0.2
    # no edge to fit (flat): NaN, not a number from noise
    assert np.isnan(fit_edge_depth(t, 100 + rng.normal(0, 30, t.size), search_um=2.0, bin_um=0.05,
                                   noise=30.0))


@pytest.mark.parametrize("seed", [0, 1])
def test_membrane_footprint_edges_against_the_drawn_areas(seed):
    """Membrane-marker footprints (the renderer's: filled ellipse with a bright rim on its edge,
    blurred by 0.3 um) of 6, 12 and 20 um by 9 um. The paper's threshold at 30% of the maximum lies
    on the rim's outer flank: areas +20% to +34% (the smallest most). At the rim's ridge: -6% to
    -13% (the blurred step of the filled interior pulls the ridge about 0.16 um inward). At the
    fitted membrane: within 2% (measured -0.8% to +0.4% over seeds 0-5), and nearer than the
    ridge for every footprint."""
    img = render_footprints((96, 400), CELLS, pixel_size_um=PX, rng=np.random.default_rng(seed))
    err = {}
    for edge in contact.FOOTPRINT_EDGES:
        lab = contact_labels(img, pixel_size_um=PX, footprint_edge=edge)
        assert lab.max() == 3
        err[edge] = area_errors(lab, CELLS)
    assert (np.abs(err["fit"]) < 0.02).all(), err["fit"]
    assert (np.abs(err["ridge"]) < 0.15).all() and (err["threshold"] > 0.15).all()
    assert (np.abs(err["fit"]) < np.abs(err["ridge"])).all()
    assert (np.abs(err["ridge"]) < np.abs(err["threshold"])).all()
    assert contact.DEFAULT_FOOTPRINT_EDGE == "fit"
    with pytest.raises(CellwetError, match="footprint_edge"):
        contact_labels(img, pixel_size_um=PX, footprint_edge="half")


@pytest.mark.parametrize("seed", [0, 3])
def test_long_footprints_are_fitted_in_every_sector(seed):
    """Footprints 24-32 um long, tilted (a PEG-bottom cell's top contact in the synthetic
    experiment): each sector's fit converges (no fallback to the ridge, which a joint fit of all
    sectors under one evaluation cap hit on one of these three with both seeds), areas within 2%."""
    cells = [(20.0 + 38 * i, 12.0, length, 9.0, ang) for i, (length, ang) in
             enumerate(((24.0, 0.05), (28.0, -0.1), (32.0, 0.2)))]
    img = render_footprints((96, 520), cells, pixel_size_um=PX, rng=np.random.default_rng(seed))
    with Warnings() as seen:
        lab = contact_labels(img, pixel_size_um=PX, footprint_edge="fit")
    assert not seen, seen
    assert (np.abs(area_errors(lab, cells)) < 0.02).all()


def test_fitted_edge_of_a_cytoplasmic_marker_is_its_blurred_boundary(rng):
    """A marker that fills the footprint with no rim (a cytoplasmic dye): a disc of radius 4 um
    (its pixels drawn) blurred by 0.3 um. The fit (chosen without a rim by Akaike's criterion)
    puts the edge where the blurred step is at half height: the area within 2% of the drawn
    pixels' (measured -1.3% to -1.5% over four noise seeds); the ridge rule finds no rim and
    keeps the paper's threshold edge, 30% of the maximum, outside it (+6.0% to +6.9%)."""
    yy, xx = np.mgrid[0:80, 0:80] * PX
    disc = (np.hypot(xx - 10, yy - 10) <= 4.0).astype(float)
    img = 100 + 1500 * ndi.gaussian_filter(disc, 0.3 / PX)
    img = np.clip(rng.poisson(img) + rng.normal(0, 10, img.shape), 0, None).astype(np.uint16)
    true = disc.sum() * PX ** 2
    fit = (contact_labels(img, pixel_size_um=PX, footprint_edge="fit") > 0).sum() * PX ** 2
    thr = (contact_labels(img, pixel_size_um=PX, footprint_edge="threshold") > 0).sum() * PX ** 2
    ridge = (contact_labels(img, pixel_size_um=PX, footprint_edge="ridge") > 0).sum() * PX ** 2
    assert abs(fit / true - 1) < 0.02
    assert ridge == thr and thr / true - 1 > 0.03


def test_an_object_whose_profile_fit_fails_keeps_its_ridge_edge(monkeypatch):
    """Where fewer than half of an object's sectors give an edge, its footprint is the ridge's,
    and a warning names it."""
    img = render_footprints((96, 400), CELLS, pixel_size_um=PX, rng=np.random.default_rng(3))
    monkeypatch.setattr(contact, "_edge_fit", lambda *a, **k: (np.nan, None, False))
    with Warnings() as seen:
        fit = contact_labels(img, pixel_size_um=PX, footprint_edge="fit")
    ridge = contact_labels(img, pixel_size_um=PX, footprint_edge="ridge")
    assert np.array_equal(fit, ridge)
    assert any("the membrane profile fit failed on 3 object(s)" in m for m in seen), seen


def test_contact_takes_the_footprint_edge(tmp_path):
    """`cellwet contact --footprint-edge`: the fitted edge (default) and the ridge give smaller
    footprints than the paper's threshold, each recorded in run.json; the top/bottom ratio of equal
    footprints is 1 whichever edge."""
    from cellwet.analysis.io import write_ome_tiff
    from cellwet.cli import main

    cells = [(15.0, 12.0, 10.0, 9.0, 0.0), (45.0, 12.0, 14.0, 9.0, 0.2)]
    for face, seed in (("top", 1), ("bottom", 2)):
        img = render_footprints((96, 280), cells, pixel_size_um=PX, rng=np.random.default_rng(seed))
        write_ome_tiff(tmp_path / f"{face}.ome.tif", img[None], axes="TYX", pixel_size_um=PX,
                       frame_interval_s=2.0)
    area = {}
    for edge in contact.FOOTPRINT_EDGES:
        args = [tmp_path / "top.ome.tif", tmp_path / "bottom.ome.tif", "--out", tmp_path / edge]
        extra = [] if edge == contact.DEFAULT_FOOTPRINT_EDGE else ["--footprint-edge", edge]
        assert main(["contact"] + [str(a) for a in args] + extra) == 0
        assert json.loads((tmp_path / edge / "run.json").read_text())["footprint_edge"] == edge
        c = pd.read_csv(tmp_path / edge / "contact.csv")
        assert len(c) == 2 and np.allclose(c.area_ratio_bottom_over_top, 1.0, atol=0.05)
        area[edge] = c.sort_values("x_um").area_top_um2.to_numpy()
    true = np.array([np.pi / 4 * c[2] * c[3] for c in cells])
    assert (np.abs(area["fit"] / true - 1) < 0.04).all()
    assert (np.abs(area["ridge"] / true - 1) < 0.15).all() and (area["threshold"] / true - 1 > 0.15).all()


def test_profile_fit_ignores_samples_outside_the_band_and_not_finite(rng):
    """Samples beyond ``search_um`` or NaN do not enter the fit (nor crash it)."""
    t = np.repeat(np.arange(-3.0, 3.0, 0.05), 8)
    y = membrane_edge_profile(t, background=100, fill=750, rim=1000, edge_depth_um=0.37, blur_um=0.3,
                              rim_um=0.41) + rng.normal(0, 30, t.size)
    y[::97] = np.nan
    inside = np.abs(t) < 2.0
    te = fit_edge_depth(t, y, search_um=2.0, bin_um=0.05, noise=30.0)
    ok = inside & np.isfinite(y)
    assert te == fit_edge_depth(t[ok], y[ok], search_um=2.0, bin_um=0.05, noise=30.0)
    assert abs(te - 0.37) < 0.02


def test_cells_joined_in_the_threshold_mask_keep_both_pieces(rng):
    """Two footprints 2.5 um apart whose masks a thin bar joins into one object (as a filopodium
    would): at the membrane the bar goes and both pieces stay under the object's label (not the
    largest only), with a warning."""
    img = render_footprints((96, 400), [(20.0, 12.0, 12.0, 9.0, 0.0), (34.5, 12.0, 12.0, 9.0, 0.0)],
                            pixel_size_um=PX, rng=rng)
    mask = contact.fluorescence_mask(img, pixel_size_um=PX, min_area_um2=7.0)
    lab = ndi.label(mask)[0]
    assert lab.max() == 2
    joined = lab > 0
    joined[46:50, int(25 / PX):int(30 / PX)] = True  # a 1 um wide bar across the 2.5 um gap
    joined = ndi.label(joined)[0].astype(np.int32)
    assert joined.max() == 1
    with Warnings() as seen:
        out = contact.fitted_footprints(joined, img, pixel_size_um=PX)
    true = 2 * np.pi / 4 * 12 * 9
    assert abs((out > 0).sum() * PX ** 2 / true - 1) < 0.03
    assert ndi.label(out > 0)[1] == 2
    assert any("fall into several pieces" in m for m in seen), seen


def test_a_cell_cut_by_the_image_border_is_left_out_of_the_contact_table(rng):
    """A footprint touching the image's border has a cut area: its cell (both faces) is left
    out, rather than reported with a wrong area, or, if cut on one face only, as a cell without
    contact on that face."""
    cells = [(30.0, 1.0, 12.0, 9.0, 0.0), (60.0, 12.0, 12.0, 9.0, 0.0)]
    top = render_footprints((96, 400), cells, pixel_size_um=PX, rng=rng)
    bottom = render_footprints((96, 400), [(30.0, 8.0, 12.0, 9.0, 0.0), cells[1]], pixel_size_um=PX, rng=rng)
    pairs = contact.contact_areas(top, bottom, pixel_size_um=PX)
    assert len(pairs) == 1 and abs(pairs.x_um.iloc[0] - 60.0) < 1.0
    assert abs(pairs.area_ratio_bottom_over_top.iloc[0] - 1) < 0.03
