"""Contact areas at the top and bottom of a chamber from confocal slices (paper, "Data
acquisition and image analysis"), and z-profiles of actin (Fig. S10c).

Pipeline per image: subtract the mean background; binarise each object at a fraction of its own
maximum intensity; dilate, fill holes, erode, smooth (a binary majority filter); connected
components give area (um^2) and outline. The threshold lies on the outer flank of a membrane
marker's rim, so by default each footprint's edge is then moved to the membrane, located by a fit
of the edge's intensity profile (:func:`fitted_footprints`); ``footprint_edge="ridge"`` moves it
to the rim's ridge instead (:func:`ridge_footprints`, a little inward of the membrane) and
``"threshold"`` keeps the paper's edge.
Cells are matched one to one between the top and bottom images by the overlap of their masks
(the assignment of greatest total overlap, then of least centroid distance). The ratio is named
in full: ``area_ratio_bottom_over_top`` (the quantity the Results discuss) and its inverse
``area_ratio_top_over_bottom`` (the Methods' wording), see NOTES.md.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import ndimage as ndi

from cellwet import CellwetError
from cellwet.analysis import make_callable


def subtract_background(image: np.ndarray, *, quantile: float = 0.5) -> np.ndarray:
    """Remove the mean background: the mean of the pixels below the ``quantile`` intensity."""
    a = np.asarray(image, dtype=np.float64)
    cut = np.quantile(a, quantile)
    bg = a[a <= cut].mean()
    return np.clip(a - bg, 0, None)


def noise_level(values: np.ndarray) -> tuple[float, float]:
    """(median, 1.4826 MAD) of an image: its background level and noise where cells cover a
    minority of the pixels."""
    v = np.asarray(values, dtype=np.float64)
    med = float(np.median(v))
    return med, 1.4826 * float(np.median(np.abs(v - med)))


def fluorescence_mask(image: np.ndarray, *, pixel_size_um: float, min_area_um2: float,
                      relative_threshold: float = 0.3, smooth_um: float = 0.5,
                      seed_threshold_sigma: float = 5.0, noise_floor_sigma: float = 3.0) -> np.ndarray:
    """Binary mask of fluorescent cells by the paper's steps.

    Seeds: pixels above ``median + seed_threshold_sigma * MAD-sigma`` of the background-subtracted
    image. Each seed component is binarised at ``relative_threshold`` of its own maximum (but never
    below ``median + noise_floor_sigma * MAD-sigma``, so a slice with no cell gives an empty
    mask), then dilate -> fill holes -> erode -> smooth -> size filter.
    """
    from skimage import morphology

    a = subtract_background(image)
    med, mad = noise_level(a)
    seeds = a > med + seed_threshold_sigma * max(mad, 1e-12)
    if not seeds.any():
        return np.zeros(a.shape, dtype=bool)
    # a cell's region: grow each seed component to where a > relative_threshold * its max
    lab, n = ndi.label(ndi.binary_dilation(seeds, iterations=2))
    maxima = ndi.maximum(a, lab, index=np.arange(1, n + 1))
    thr_img = np.zeros_like(a)
    # assign each pixel the threshold of the nearest seed component (watershed-free and fast)
    _, (iy, ix) = ndi.distance_transform_edt(lab == 0, return_indices=True)
    nearest = lab[iy, ix]
    thr_img = relative_threshold * np.concatenate([[np.inf], maxima])[nearest]
    # never below the noise: on a slice with no cell the brightest noise pixel is a seed, and a
    # fraction of its value lies inside the noise, which would make the whole image one object
    thr_img = np.maximum(thr_img, med + noise_floor_sigma * max(mad, 1e-12))
    mask = a > thr_img
    r = max(1, int(round(smooth_um / pixel_size_um)))
    se = morphology.disk(r)
    mask = ndi.binary_dilation(mask, structure=se)
    mask = ndi.binary_fill_holes(mask)
    mask = ndi.binary_erosion(mask, structure=se, border_value=1)  # a cell cut by the border stays cut
    mask = ndi.median_filter(mask.astype(np.uint8), size=2 * r + 1).astype(bool)
    min_px = max(1, int(min_area_um2 / pixel_size_um ** 2))
    return morphology.remove_small_objects(mask, max_size=min_px - 1) if min_px > 1 else mask


MEASURE_COLUMNS = ["label", "area_um2", "x_um", "y_um", "perimeter_um"]


def measure_objects(labels: np.ndarray, *, pixel_size_um: float) -> pd.DataFrame:
    """Area, centroid and outline length of each labelled object.

    Parameters
    ----------
    labels : 2D integer array
        0 = background (not modified).
    pixel_size_um : float

    Returns
    -------
    DataFrame
        One row per object in increasing ``label`` order, columns :data:`MEASURE_COLUMNS`
        (``label`` int64; ``area_um2``, ``x_um``, ``y_um``, ``perimeter_um`` float, scikit-image's
        ``regionprops_table``), typed also when empty.
    """
    from skimage import measure

    p = measure.regionprops_table(labels, properties=("label", "area", "centroid", "perimeter"))
    return pd.DataFrame({"label": np.asarray(p["label"], dtype=np.int64),
                         "area_um2": np.asarray(p["area"], dtype=float) * pixel_size_um ** 2,
                         "x_um": np.asarray(p["centroid-1"], dtype=float) * pixel_size_um,
                         "y_um": np.asarray(p["centroid-0"], dtype=float) * pixel_size_um,
                         "perimeter_um": np.asarray(p["perimeter"], dtype=float) * pixel_size_um},
                        columns=MEASURE_COLUMNS)


FOOTPRINT_EDGES = ("fit", "ridge", "threshold")
DEFAULT_FOOTPRINT_EDGE = "fit"


def check_footprint_edge(footprint_edge: str, *, name: str = "footprint_edge") -> None:
    """Refuse an edge that is not one of :data:`FOOTPRINT_EDGES` (``name``: the option's name in
    the caller's terms, e.g. the CLI flag)."""
    if footprint_edge not in FOOTPRINT_EDGES:
        raise CellwetError(f"{name} {footprint_edge!r}: expected one of {', '.join(FOOTPRINT_EDGES)}")


def membrane_edge_profile(depth_um: np.ndarray, *, background: float, fill: float, rim: float,
                          edge_depth_um: float, blur_um: float, rim_um: float) -> np.ndarray:
    r"""Intensity across a membrane-marker footprint's edge, at signed depth ``t`` (um, positive
    inward) from a reference line:

    .. math:: I(t) = I_0 + F\,\Phi\!\left(\frac{t - t_e}{\sigma}\right)
              + M \exp\!\left(-\frac{(t - t_e)^2}{2 s^2}\right)

    the filled contact plane (level ``F`` above the background ``I_0``) ending at the membrane
    ``t_e``, blurred by a Gaussian of standard deviation ``sigma`` (``blur_um``; ``Phi`` the normal
    CDF), plus the membrane's rim of height ``M`` and width ``s`` (``rim_um``) centred on it."""
    z = (np.asarray(depth_um, dtype=float) - edge_depth_um)
    from scipy.special import ndtr
    return background + fill * ndtr(z / blur_um) + rim * np.exp(-0.5 * (z / rim_um) ** 2)


def _binned(depth_um, intensity, search_um, bin_um):
    """Mean depth, mean intensity and sqrt(count) per occupied bin of depth, over the finite
    samples within ``search_um`` of the edge."""
    depth_um = np.asarray(depth_um, dtype=float)
    intensity = np.asarray(intensity, dtype=float)
    ok = np.isfinite(depth_um) & np.isfinite(intensity) & (np.abs(depth_um) < search_um)
    depth_um, intensity = depth_um[ok], intensity[ok]
    b = np.floor((depth_um + search_um) / bin_um).astype(int)
    cnt = np.bincount(b)
    ok = cnt > 0
    return ((np.bincount(b, depth_um) / np.maximum(cnt, 1))[ok],
            (np.bincount(b, intensity) / np.maximum(cnt, 1))[ok], np.sqrt(cnt[ok]))


def _least_squares_profile(tm, ym, w, p0, *, with_rim: bool, search_um: float):
    """Fit :func:`membrane_edge_profile` to binned depths ``tm``, intensities ``ym`` and weights
    ``w``, with its analytic Jacobian; returns scipy's result. Parameters: background, fill, edge
    depth, blur ``sigma``, and with the rim its height and its own width ``r``: the rim is the
    membrane blurred by the same point spread function as the fill's step, so its width is
    ``s = sqrt(sigma^2 + r^2) >= sigma`` (without the bound the fit can trade a wider step for a
    deeper edge under a narrow rim)."""
    from scipy import optimize
    from scipy.special import ndtr

    lo = np.array([-np.inf, 0.0, -search_um, 0.05] + ([0.0, 0.0] if with_rim else []))
    hi = np.array([np.inf, np.inf, search_um, 2.0] + ([np.inf, 2.0] if with_rim else []))
    p0 = np.clip(np.asarray(p0, dtype=float), lo + 1e-6, hi - 1e-6)

    def resid(p):
        rim, rim_um = (p[4], np.hypot(p[3], p[5])) if with_rim else (0.0, 1.0)
        return w * (membrane_edge_profile(tm, background=p[0], fill=p[1], rim=rim, edge_depth_um=p[2],
                                          blur_um=p[3], rim_um=rim_um) - ym)

    def jac(p):
        z = tm - p[2]
        phi = np.exp(-0.5 * (z / p[3]) ** 2) / np.sqrt(2 * np.pi)
        cols = [np.ones_like(z), ndtr(z / p[3]), -p[1] * phi / p[3], -p[1] * phi * z / p[3] ** 2]
        if with_rim:
            sr = np.hypot(p[3], p[5])
            g = np.exp(-0.5 * (z / sr) ** 2)
            d_s = p[4] * g * z ** 2 / sr ** 3  # d I / d s
            cols[2] = cols[2] + p[4] * g * z / sr ** 2
            cols[3] = cols[3] + d_s * p[3] / sr
            cols += [g, d_s * p[5] / sr]
        return w[:, None] * np.column_stack(cols)

    # a fit that has not converged in 100 evaluations (15-60 are typical) does not hold: NaN edge
    return optimize.least_squares(resid, p0, jac=jac, bounds=(lo, hi), max_nfev=100)


def _edge_depth_or_nan(r, p, *, with_rim: bool, search_um: float, noise: float) -> float:
    """A block's fitted edge depth, NaN where the fit does not hold (see :func:`fit_edge_depth`)."""
    te = float(p[2])
    contrast = p[1] + (p[4] if with_rim else 0.0)
    if not r.success or abs(te) > search_um - 0.1 or contrast < 5 * noise:
        return np.nan
    return te


def _edge_fit(depth_um, intensity, *, search_um, bin_um, noise):
    """(t_e or NaN, parameters, with_rim): see :func:`fit_edge_depth`."""
    tm, ym, w = _binned(depth_um, intensity, search_um, bin_um)
    if tm.size < 8:
        return np.nan, None, False
    inner = ym[tm > search_um - 0.5]
    fill0 = inner.mean() if inner.size else ym[-1]
    k = int(np.argmax(ym))
    base = [ym[0], max(fill0 - ym[0], noise), tm[k], 0.3]
    fits = []
    for p0, with_rim in ((base + [max(ym[k] - fill0, noise), 0.3], True), (base, False)):
        r = _least_squares_profile(tm, ym, w, p0, with_rim=with_rim, search_um=search_um)
        rss = max(float(np.sum(r.fun ** 2)), 1e-300)
        fits.append((tm.size * np.log(rss) + 2 * len(p0), r, with_rim))
    _, r, with_rim = min(fits, key=lambda f: f[0])
    return _edge_depth_or_nan(r, r.x, with_rim=with_rim, search_um=search_um, noise=noise), r.x, with_rim


def _sector_edges(blocks, start, *, with_rim, search_um, noise) -> np.ndarray:
    """Each block's (sector's) edge depth, each from its own fit started at ``start``; NaN for a
    block of fewer than 8 bins or whose fit does not hold. (One joint problem for all sectors was
    no faster, and its slowest sector held the others to its evaluation count.)"""
    te = np.full(len(blocks), np.nan)
    for k, b in enumerate(blocks):
        if b[0].size >= 8:
            r = _least_squares_profile(*b, start, with_rim=with_rim, search_um=search_um)
            te[k] = _edge_depth_or_nan(r, r.x, with_rim=with_rim, search_um=search_um, noise=noise)
    return te


def fit_edge_depth(depth_um: np.ndarray, intensity: np.ndarray, *, search_um: float, bin_um: float,
                   noise: float) -> float:
    """The membrane's depth ``t_e`` (um) by a least-squares fit of :func:`membrane_edge_profile`
    to the mean intensity in bins of depth (weighted by the square root of each bin's count). The
    profile is fitted with its rim and without (``M = 0``, a marker that fills the footprint with
    no rim), and the rim kept where it lowers Akaike's criterion ``n ln(RSS) + 2k``. NaN where the
    fit does not hold: fewer than 8 bins, no convergence in 100 evaluations, the edge within 0.1
    um of the searched band's ends, or an edge contrast ``F + M`` under 5 ``noise``."""
    return _edge_fit(depth_um, intensity, search_um=search_um, bin_um=bin_um, noise=noise)[0]


def signed_depth(mask: np.ndarray, *, step_px: float = 0.1, near_px: float | None = None) -> np.ndarray:
    """Signed distance (px, positive inside) of every pixel centre from a mask's edge, taken as
    the half level of the mask smoothed by a 1-px Gaussian (the staircase of the pixels' edges
    smoothed to a curve enclosing about the same area for an object much larger than a pixel:
    -1.75% at a radius of 8 px, -0.44% at 16), sampled every ``step_px`` along its outline. Near a
    curved or slanted edge it varies continuously, where a distance transform's values come in a
    few discrete levels (0.5, 0.91, 1.5 px ...), so that the pixels deeper than a fraction of a
    pixel enclose about the area of that depth's curve (along a straight row of pixels the
    depths still step by 1 px; a depth fitted in the same coordinate is counted consistently).
    The array's border is not an edge: the mask is continued beyond it (an object cut by the
    image border has edges only where it ends inside the image). With ``near_px``, pixels farther
    than that from the edge (by the distance transform, within a pixel of the true distance) get
    the distance transform's value instead, which saves the exact distance's cost."""
    from scipy.spatial import cKDTree
    from skimage import measure

    soft = ndi.gaussian_filter(np.pad(mask.astype(float), 2, mode="edge"), 1.0)
    lines = measure.find_contours(soft, 0.5)
    inside = soft[2:-2, 2:-2] >= 0.5
    if not lines:
        return np.where(inside, np.inf, -np.inf)
    pts = []
    for c in lines:
        seg = np.diff(c, axis=0)
        n = np.maximum(1, np.ceil(np.hypot(*seg.T) / step_px)).astype(int)
        f = np.concatenate([np.arange(k) / k for k in n])
        i = np.repeat(np.arange(len(seg)), n)
        pts.append(c[i] + f[:, None] * seg[i])
    tree = cKDTree(np.concatenate(pts) - 2)
    if near_px is None:
        yy, xx = np.indices(mask.shape)
        d, _ = tree.query(np.column_stack([yy.ravel(), xx.ravel()]))
        return np.where(inside, 1, -1) * d.reshape(mask.shape)
    rough = np.where(inside, ndi.distance_transform_edt(inside) - 0.5, 0.5 - ndi.distance_transform_edt(~inside))
    near = np.abs(rough) < near_px + 1
    d, _ = tree.query(np.argwhere(near))
    rough[near] = np.where(inside[near], 1, -1) * d
    return rough


def fitted_footprints(labels: np.ndarray, image: np.ndarray, *, pixel_size_um: float,
                      search_um: float = 2.0, n_sectors: int = 8) -> np.ndarray:
    """Move each object's edge to its membrane, located by fitting the edge's profile.

    Per object, the signed distance ``t`` from its mask's edge (positive inward,
    :func:`signed_depth`) of every pixel within ``search_um`` of it and nearer this object than
    any other. A fit of the background-subtracted intensity against ``t`` over the whole outline
    (:func:`fit_edge_depth`) chooses the profile (with a rim or without) and starts the fit in each
    of ``n_sectors`` angular sectors around the centroid, which gives the membrane's depth ``t_e``
    there. The footprint is the object's pixels with ``t >= t_e(theta)`` (``t_e`` interpolated
    periodically between the sectors' centres), holes filled; of several pieces, those of at least
    a tenth of the largest (logged: cells joined in the threshold's mask). The ridge of the rim
    (:func:`ridge_footprints`) lies where the rim's fall balances the blurred fill's rise, inward
    of the membrane by about ``F s^2 / (sqrt(2 pi) sigma M)`` (0.16 um for the synthetic
    experiment's footprints: ``F`` 0.5, ``M`` 0.69, ``s`` 0.41 um, ``sigma`` 0.3 um), which is
    relatively more of a small footprint; the fitted edge is where the fill ends and the rim is
    centred, to the fit's precision. Sectors let the edge depth and the rim's width vary around
    an elongated footprint. A sector whose fit fails takes the edge interpolated from the others;
    an object with fewer than half its sectors fitted keeps its ridge edge
    (:func:`ridge_footprints`), logged."""
    import logging

    a = subtract_background(image)
    noise = max(noise_level(a)[1], 1e-12)
    px = float(pixel_size_um)
    out = np.zeros_like(labels)
    _, (iy, ix) = ndi.distance_transform_edt(labels == 0, return_indices=True)
    nearest = labels[iy, ix]
    pad = int(np.ceil(search_um / px)) + 2
    fallback, split = [], []
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        sl = tuple(slice(max(0, s.start - pad), min(n, s.stop + pad)) for s, n in zip(sl, labels.shape))
        obj = labels[sl] == i
        mine = nearest[sl] == i
        depth = signed_depth(obj, near_px=search_um / px + 1) * px
        cy, cx = ndi.center_of_mass(obj)
        yy, xx = np.indices(obj.shape)
        theta = np.arctan2(yy - cy, xx - cx)
        sector = np.floor((theta + np.pi) / (2 * np.pi) * n_sectors).astype(int) % n_sectors
        band = mine & (np.abs(depth) < search_um)
        # the whole outline's profile chooses the model (rim or none) and starts each sector's fit
        _, start, with_rim = _edge_fit(depth[band], a[sl][band], search_um=search_um, bin_um=0.5 * px,
                                       noise=noise)
        if start is None:
            te = np.full(n_sectors, np.nan)
        else:
            blocks = [_binned(depth[band & (sector == k)], a[sl][band & (sector == k)], search_um, 0.5 * px)
                      for k in range(n_sectors)]
            te = _sector_edges(blocks, start, with_rim=with_rim, search_um=search_um, noise=noise)
        good = np.isfinite(te)
        if good.sum() < max(1, n_sectors / 2):
            fallback.append(i)
            continue
        centre = -np.pi + (np.arange(n_sectors) + 0.5) * 2 * np.pi / n_sectors
        c, v = centre[good], te[good]
        t_edge = np.interp(theta, np.r_[c[-1] - 2 * np.pi, c, c[0] + 2 * np.pi], np.r_[v[-1], v, v[0]])
        keep = ndi.binary_fill_holes(mine & (depth >= t_edge)) & mine
        pieces, n = ndi.label(keep)
        if n > 1:  # specks cut off by the moved edge go; pieces of a tenth of the largest stay
            size = ndi.sum(keep, pieces, range(1, n + 1))
            big = np.flatnonzero(size >= 0.1 * size.max()) + 1
            keep = np.isin(pieces, big)
            if big.size > 1:
                split.append(i)
        out[sl][keep] = i
    if fallback:
        ridge = ridge_footprints(np.where(np.isin(labels, fallback), labels, 0), image, pixel_size_um=px)
        out[ridge > 0] = ridge[ridge > 0]
        logging.getLogger(__name__).warning(
            "footprint edge: the membrane profile fit failed on %d object(s) (labels %s); their "
            "edges are at the rim's ridge", len(fallback), ", ".join(map(str, fallback[:10])))
    if split:
        logging.getLogger(__name__).warning(
            "footprint edge: %d object(s) (labels %s) fall into several pieces at the membrane (cells "
            "joined by a thin bridge in the threshold's mask?); each keeps its pieces under one label",
            len(split), ", ".join(map(str, split[:10])))
    return out


def ridge_footprints(labels: np.ndarray, image: np.ndarray, *, pixel_size_um: float, search_um: float = 1.5,
                     rim_contrast: float = 1.1) -> np.ndarray:
    """Move each object's edge inward to the ridge of its membrane rim.

    A membrane marker outlines a footprint with a bright rim centred on the membrane; a threshold at
    a fraction of the object's maximum lies on the rim's outer flank, so the mask adds a band about
    the rim's half-width all round (relatively more to a small footprint). Per object, the mean
    background-subtracted intensity at each depth from the mask's edge (the Euclidean distance
    transform, 1-px bins, up to ``search_um``) peaks at the rim; the footprint is the object's pixels
    at least that deep (the peak located to a fraction of a pixel by a parabola through its bins).
    An object whose peak is not ``rim_contrast`` times brighter than its interior (more than 1 um
    deeper) has no rim (a cytoplasmic marker) and keeps its mask."""
    a = subtract_background(image)
    out = np.zeros_like(labels)
    deep = max(1, int(np.ceil(1.0 / pixel_size_um)))
    nb = max(2, int(np.ceil(search_um / pixel_size_um)))
    for i, sl in enumerate(ndi.find_objects(labels), start=1):
        if sl is None:
            continue
        sl = tuple(slice(max(0, s.start - 1), s.stop + 1) for s in sl)
        obj = labels[sl] == i
        edt = ndi.distance_transform_edt(obj)
        depth = np.rint(edt[obj]).astype(int)
        n = depth.max() + 1
        count = np.bincount(depth, minlength=n)
        prof = np.bincount(depth, weights=a[sl][obj], minlength=n) / np.maximum(count, 1)
        k = 1 + int(np.argmax(prof[1:min(nb, n - 1) + 1])) if n > 2 else 1
        inner = prof[k + deep:][count[k + deep:] > 0]
        if not inner.size or not prof[k] > rim_contrast * inner.mean():
            out[sl][obj] = i
            continue
        peak = float(k)
        if k >= 2 and k + 1 < n:
            y0, y1, y2 = prof[k - 1:k + 2]
            den = y0 - 2 * y1 + y2
            if den < 0:
                peak = k + 0.5 * (y0 - y2) / den
        keep = ndi.binary_fill_holes(obj & (edt >= peak))
        out[sl][keep] = i
    return out


def contact_labels(image: np.ndarray, *, pixel_size_um: float, cell_diameter_um: float = 10.0,
                   relative_threshold: float = 0.3, footprint_edge: str = DEFAULT_FOOTPRINT_EDGE) -> np.ndarray:
    """Label the footprints of a contact slice: :func:`fluorescence_mask` (the paper's steps),
    then with ``footprint_edge="fit"`` (the default) each edge moved to the membrane by a fit of
    its profile (:func:`fitted_footprints`), with ``"ridge"`` to its membrane rim's ridge
    (:func:`ridge_footprints`); ``"threshold"`` keeps the threshold's edge."""
    a = np.asarray(image)
    if a.ndim != 2:
        raise CellwetError(f"contact image: expected a 2D image, got shape {a.shape}")
    check_footprint_edge(footprint_edge)
    min_area = 0.1 * np.pi * cell_diameter_um ** 2 / 4
    mask = fluorescence_mask(a, pixel_size_um=pixel_size_um, min_area_um2=min_area,
                             relative_threshold=relative_threshold)
    lab = ndi.label(mask)[0].astype(np.int32)
    if footprint_edge == "ridge" and lab.max():
        lab = ridge_footprints(lab, a, pixel_size_um=pixel_size_um)
    elif footprint_edge == "fit" and lab.max():
        lab = fitted_footprints(lab, a, pixel_size_um=pixel_size_um)
    return lab


def _assign(score: np.ndarray, allowed: np.ndarray, *, maximize: bool) -> list[tuple[int, int]]:
    """The (row, column) pairs of a one-to-one assignment over the ``allowed`` entries of ``score``
    by scipy's ``linear_sum_assignment``: with ``maximize`` the greatest total score (a disallowed
    entry scores 0); else as many pairs as possible, then the least total score. Pairs on a
    disallowed entry are dropped."""
    from scipy.optimize import linear_sum_assignment

    if not allowed.any():
        return []
    if maximize:
        cost = np.where(allowed, -score, 0.0)
    else:  # a disallowed pair costs more than all allowed ones together
        cost = np.where(allowed, score, np.abs(score[allowed]).sum() + 1.0)
    r, c = linear_sum_assignment(cost)
    return [(int(i), int(j)) for i, j in zip(r, c) if allowed[i, j]]


MATCH_COLUMNS = ["label_top", "label_bottom", "x_um", "y_um", "area_top_um2", "area_bottom_um2",
                 "area_ratio_bottom_over_top", "area_ratio_top_over_bottom"]


def match_top_bottom(top_labels: np.ndarray, bottom_labels: np.ndarray, *,
                     pixel_size_um: float, max_distance_um: float = 10.0) -> pd.DataFrame:
    """Pair cells between the top and bottom masks, one to one.

    First the overlapping cells, by the assignment of greatest total overlap (the pixel overlaps
    of scikit-image's ``contingency_table``, solved by scipy's ``linear_sum_assignment``); then,
    among the cells left, the assignment of least total centroid distance within
    ``max_distance_um``. A cell seen on one face with no partner on the other has a contact area
    of zero there (label 0), a valid measurement (a cell that left that face): its ratio
    ``other / this`` is 0 and ``this / other`` is undefined (NaN).

    Parameters
    ----------
    top_labels, bottom_labels : 2D integer arrays of one shape
        The footprints of the two faces, 0 = background (not modified).
    pixel_size_um : float
    max_distance_um : float
        The largest centroid distance of a pair that does not overlap.

    Returns
    -------
    DataFrame
        Columns :data:`MATCH_COLUMNS` (labels int, the rest float): the pairs by ``label_top``,
        then the top cells without a partner, then the bottom cells without one.
    """
    from skimage.metrics import contingency_table

    top = measure_objects(top_labels, pixel_size_um=pixel_size_um).set_index("label")
    bot = measure_objects(bottom_labels, pixel_size_um=pixel_size_um).set_index("label")
    pairs: list[tuple[int, int]] = []
    if len(top) and len(bot):
        ov = contingency_table(np.asarray(top_labels), np.asarray(bottom_labels), ignore_labels=[0])
        ov = ov[top.index.to_numpy()][:, bot.index.to_numpy()].toarray()
        pairs = _assign(ov, ov > 0, maximize=True)
        free_t = np.setdiff1d(np.arange(len(top)), [i for i, _ in pairs])
        free_b = np.setdiff1d(np.arange(len(bot)), [j for _, j in pairs])
        d = np.hypot(top.x_um.to_numpy()[free_t, None] - bot.x_um.to_numpy()[None, free_b],
                     top.y_um.to_numpy()[free_t, None] - bot.y_um.to_numpy()[None, free_b])
        pairs += [(int(free_t[i]), int(free_b[j])) for i, j in _assign(d, d <= max_distance_um, maximize=False)]
    pairs.sort()
    rt, rb = top.iloc[[i for i, _ in pairs]], bot.iloc[[j for _, j in pairs]]
    matched = pd.DataFrame({"label_top": rt.index.to_numpy(), "label_bottom": rb.index.to_numpy(),
                            "x_um": 0.5 * (rt.x_um.to_numpy() + rb.x_um.to_numpy()),
                            "y_um": 0.5 * (rt.y_um.to_numpy() + rb.y_um.to_numpy()),
                            "area_top_um2": rt.area_um2.to_numpy(), "area_bottom_um2": rb.area_um2.to_numpy(),
                            "area_ratio_bottom_over_top": rb.area_um2.to_numpy() / rt.area_um2.to_numpy(),
                            "area_ratio_top_over_bottom": rt.area_um2.to_numpy() / rb.area_um2.to_numpy()})
    # top cells with no bottom partner: no bottom contact; bottom cells with no top partner: no top contact
    lone_t = top.drop(index=rt.index)
    lone_b = bot.drop(index=rb.index)
    only_top = pd.DataFrame({"label_top": lone_t.index.to_numpy(), "label_bottom": 0, "x_um": lone_t.x_um,
                             "y_um": lone_t.y_um, "area_top_um2": lone_t.area_um2, "area_bottom_um2": 0.0,
                             "area_ratio_bottom_over_top": 0.0, "area_ratio_top_over_bottom": np.nan})
    only_bot = pd.DataFrame({"label_top": 0, "label_bottom": lone_b.index.to_numpy(), "x_um": lone_b.x_um,
                             "y_um": lone_b.y_um, "area_top_um2": 0.0, "area_bottom_um2": lone_b.area_um2,
                             "area_ratio_bottom_over_top": np.nan, "area_ratio_top_over_bottom": 0.0})
    parts = [p.reset_index(drop=True) for p in (matched, only_top, only_bot) if len(p)]
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=MATCH_COLUMNS)
    return out[MATCH_COLUMNS].astype({c: int if c.startswith("label") else float for c in MATCH_COLUMNS})


def outlines(labels: np.ndarray, *, pixel_size_um: float) -> pd.DataFrame:
    """The outline of each labelled object as ordered points (um): label, point, x_um, y_um."""
    from skimage import measure

    rows = []
    for lab in np.unique(labels[labels > 0]):
        cs = measure.find_contours((labels == lab).astype(float), 0.5)
        if not cs:
            continue
        c = max(cs, key=len)
        rows.append(pd.DataFrame({"label": int(lab), "point": np.arange(len(c)),
                                  "x_um": c[:, 1] * pixel_size_um, "y_um": c[:, 0] * pixel_size_um}))
    cols = ["label", "point", "x_um", "y_um"]
    return pd.concat(rows, ignore_index=True)[cols] if rows else pd.DataFrame(columns=cols)


def border_labels(labels: np.ndarray) -> set[int]:
    """The labels that touch the image's border (their footprints are cut)."""
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return set(int(v) for v in np.unique(edge) if v)


def contact_areas(top: np.ndarray, bottom: np.ndarray, *, pixel_size_um: float,
                  cell_diameter_um: float = 10.0, relative_threshold: float = 0.3,
                  with_outlines: bool = False, footprint_edge: str = DEFAULT_FOOTPRINT_EDGE):
    """Matched top/bottom contact areas and their ratios for one pair of confocal slices
    (and, with ``with_outlines``, the outlines of the matched cells); ``footprint_edge``: see
    :func:`contact_labels`. A cell whose footprint touches the image's border on either face is
    left out (its area is cut; logged at info level)."""
    lt = contact_labels(top, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                        relative_threshold=relative_threshold, footprint_edge=footprint_edge)
    lb = contact_labels(bottom, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                        relative_threshold=relative_threshold, footprint_edge=footprint_edge)
    pairs = match_top_bottom(lt, lb, pixel_size_um=pixel_size_um)
    # a footprint cut by the image's border has no measurable area, and its cell no ratio: the
    # pair goes (not the one face only, which would read as a cell without contact on the other)
    cut_t, cut_b = border_labels(lt), border_labels(lb)
    cut = pairs.label_top.isin(cut_t) | pairs.label_bottom.isin(cut_b)
    if cut.any():
        import logging

        logging.getLogger(__name__).info("contact: %d cell(s) cut by the image border left out", int(cut.sum()))
        pairs = pairs[~cut].reset_index(drop=True)
    if not with_outlines:
        return pairs
    ot = outlines(lt, pixel_size_um=pixel_size_um)
    ob = outlines(lb, pixel_size_um=pixel_size_um)
    ot = ot[ot.label.isin(pairs.label_top)].assign(surface="top")
    ob = ob[ob.label.isin(pairs.label_bottom)].assign(surface="bottom")
    return pairs, pd.concat([ot, ob], ignore_index=True)


def z_profile(stack_zyx: np.ndarray, mask: np.ndarray | None = None) -> pd.DataFrame:
    """Mean intensity per z-slice (inside ``mask`` if given), background-subtracted and
    normalised to its maximum (Fig. S10c). Columns: z_index, mean_intensity, normalised."""
    a = np.asarray(stack_zyx, dtype=np.float64)
    if a.ndim != 3:
        raise CellwetError(f"z-stack: expected Z x Y x X, got shape {a.shape}")
    if mask is None:
        mask = a.max(axis=0) > np.quantile(a.max(axis=0), 0.75)
    means = np.array([s[mask].mean() for s in a])
    bg = np.array([s[~mask].mean() if (~mask).any() else 0.0 for s in a])
    sig = means - bg
    top = sig.max()
    return pd.DataFrame({"z_index": np.arange(len(a)), "mean_intensity": means,
                         "normalised": sig / top if top > 0 else sig})


make_callable(__name__)  # the module is also the call of its name (cellwet.analysis.api)
