"""Contact areas at the top and bottom of a chamber from confocal slices (paper, "Data
acquisition and image analysis"), and z-profiles of actin (Fig. S10c).

Pipeline per image: subtract the mean background; binarise each object at a fraction of its own
maximum intensity; dilate, fill holes, erode, smooth (a binary majority filter); connected
components give area (um^2) and outline. The threshold lies on the outer flank of a membrane
marker's rim, so by default each footprint's edge is then moved inward to the rim's ridge, the
membrane (:func:`ridge_footprints`; ``footprint_edge="threshold"`` keeps the paper's edge).
Cells are matched between the top and bottom images by overlap of their masks (greatest
overlap, then nearest centroid). The ratio is named in full: ``area_ratio_bottom_over_top`` (the
quantity the Results discuss) and its inverse ``area_ratio_top_over_bottom`` (the Methods'
wording), see NOTES.md.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import ndimage as ndi

from cellwet import CellwetError


def subtract_background(image: np.ndarray, *, quantile: float = 0.5) -> np.ndarray:
    """Remove the mean background: the mean of the pixels below the ``quantile`` intensity."""
    a = np.asarray(image, dtype=np.float64)
    cut = np.quantile(a, quantile)
    bg = a[a <= cut].mean()
    return np.clip(a - bg, 0, None)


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
    med = np.median(a)
    mad = np.median(np.abs(a - med)) * 1.4826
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
    mask = ndi.binary_erosion(mask, structure=se)
    mask = ndi.median_filter(mask.astype(np.uint8), size=2 * r + 1).astype(bool)
    min_px = max(1, int(min_area_um2 / pixel_size_um ** 2))
    return morphology.remove_small_objects(mask, max_size=min_px - 1) if min_px > 1 else mask


def measure_objects(labels: np.ndarray, *, pixel_size_um: float) -> pd.DataFrame:
    """Area (um^2), centroid (um) and outline length of each labelled object."""
    from skimage import measure

    rows = []
    for r in measure.regionprops(labels):
        cy, cx = r.centroid
        rows.append(dict(label=r.label, area_um2=r.area * pixel_size_um ** 2,
                         x_um=cx * pixel_size_um, y_um=cy * pixel_size_um,
                         perimeter_um=r.perimeter * pixel_size_um))
    return pd.DataFrame(rows, columns=["label", "area_um2", "x_um", "y_um", "perimeter_um"])


FOOTPRINT_EDGES = ("ridge", "threshold")
DEFAULT_FOOTPRINT_EDGE = "ridge"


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
    then with ``footprint_edge="ridge"`` each edge moved to its membrane rim's ridge
    (:func:`ridge_footprints`); ``"threshold"`` keeps the threshold's edge."""
    a = np.asarray(image)
    if a.ndim != 2:
        raise CellwetError(f"contact image: expected a 2D image, got shape {a.shape}")
    if footprint_edge not in FOOTPRINT_EDGES:
        raise CellwetError(f"footprint_edge {footprint_edge!r}: expected one of {', '.join(FOOTPRINT_EDGES)}")
    min_area = 0.1 * np.pi * cell_diameter_um ** 2 / 4
    mask = fluorescence_mask(a, pixel_size_um=pixel_size_um, min_area_um2=min_area,
                             relative_threshold=relative_threshold)
    lab = ndi.label(mask)[0].astype(np.int32)
    if footprint_edge == "ridge" and lab.max():
        lab = ridge_footprints(lab, a, pixel_size_um=pixel_size_um)
    return lab


def match_top_bottom(top_labels: np.ndarray, bottom_labels: np.ndarray, *,
                     pixel_size_um: float, max_distance_um: float = 10.0) -> pd.DataFrame:
    """Pair cells between the top and bottom masks: greatest overlap, else nearest centroid
    within ``max_distance_um``. One row per cell: a cell seen on one face with no partner on the
    other has a contact area of zero there (label 0), a valid measurement (a cell that left that
    face): its ratio ``other / this`` is 0 and ``this / other`` is undefined (NaN)."""
    top = measure_objects(top_labels, pixel_size_um=pixel_size_um).set_index("label")
    bot = measure_objects(bottom_labels, pixel_size_um=pixel_size_um).set_index("label")
    rows = []
    used_b: set[int] = set()
    for lt, rt in top.iterrows():
        overlap = bottom_labels[top_labels == lt]
        overlap = overlap[overlap > 0]
        cand = None
        if overlap.size:
            vals, counts = np.unique(overlap, return_counts=True)
            for v in vals[np.argsort(-counts)]:
                if int(v) not in used_b:
                    cand = int(v)
                    break
        if cand is None and len(bot):
            d = np.hypot(bot.x_um - rt.x_um, bot.y_um - rt.y_um)
            d = d[~d.index.isin(list(used_b))]
            if len(d) and d.min() <= max_distance_um:
                cand = int(d.idxmin())
        if cand is None:
            continue
        used_b.add(cand)
        rb = bot.loc[cand]
        rows.append(dict(label_top=int(lt), label_bottom=cand, x_um=0.5 * (rt.x_um + rb.x_um),
                         y_um=0.5 * (rt.y_um + rb.y_um), area_top_um2=rt.area_um2,
                         area_bottom_um2=rb.area_um2,
                         area_ratio_bottom_over_top=rb.area_um2 / rt.area_um2,
                         area_ratio_top_over_bottom=rt.area_um2 / rb.area_um2))
    for lt, rt in top.iterrows():  # top cells with no bottom partner: no bottom contact
        if int(lt) not in {r["label_top"] for r in rows}:
            rows.append(dict(label_top=int(lt), label_bottom=0, x_um=rt.x_um, y_um=rt.y_um,
                             area_top_um2=rt.area_um2, area_bottom_um2=0.0,
                             area_ratio_bottom_over_top=0.0, area_ratio_top_over_bottom=np.nan))
    for lb, rb in bot.iterrows():  # bottom cells with no top partner: no top contact
        if int(lb) not in used_b:
            rows.append(dict(label_top=0, label_bottom=int(lb), x_um=rb.x_um, y_um=rb.y_um,
                             area_top_um2=0.0, area_bottom_um2=rb.area_um2,
                             area_ratio_bottom_over_top=np.nan, area_ratio_top_over_bottom=0.0))
    cols = ["label_top", "label_bottom", "x_um", "y_um", "area_top_um2", "area_bottom_um2",
            "area_ratio_bottom_over_top", "area_ratio_top_over_bottom"]
    out = pd.DataFrame(rows, columns=cols)
    return out.astype({c: int if c.startswith("label") else float for c in cols})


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


def contact_areas(top: np.ndarray, bottom: np.ndarray, *, pixel_size_um: float,
                  cell_diameter_um: float = 10.0, relative_threshold: float = 0.3,
                  with_outlines: bool = False, footprint_edge: str = DEFAULT_FOOTPRINT_EDGE):
    """Matched top/bottom contact areas and their ratios for one pair of confocal slices
    (and, with ``with_outlines``, the outlines of the matched cells); ``footprint_edge``: see
    :func:`contact_labels`."""
    lt = contact_labels(top, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                        relative_threshold=relative_threshold, footprint_edge=footprint_edge)
    lb = contact_labels(bottom, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                        relative_threshold=relative_threshold, footprint_edge=footprint_edge)
    pairs = match_top_bottom(lt, lb, pixel_size_um=pixel_size_um)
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
