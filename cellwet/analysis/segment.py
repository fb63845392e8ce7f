"""Label-free and fluorescence segmentation of cells, with parameters in um.

All functions take the image first and options keyword-only, and return a new label image
(0 = background); the input is never modified.

* ``dic``: DIC shows a cell as shear relief (a bright and a dark flank along the shear axis) on a
  flat background. Two methods (``dic_method``):

  - ``"reconstruct"``: the image is, to first order, the derivative of the optical thickness along
    the shear axis, so :func:`reconstruct_thickness` integrates it back (regularised, in Fourier
    space); cells become positive blobs, thresholded at a multiple of the reconstruction's noise,
    filled, opened, size-filtered and split by a watershed on the thickness from its maxima
    (:func:`thickness_mask`, :func:`split_by_thickness`). The shear angle is the microscope's.
  - ``"texture"``: the local standard deviation of the flattened image at the scale of
    ``texture_um`` marks cells. Otsu threshold, fill holes, opening, size filter, then a
    distance-transform watershed splits touching cells. It needs no shear angle, but it sees a
    smooth cell's rim with two gaps (no relief where the edge runs along the shear axis).
* ``phase``: phase contrast shows halos and dark cytoplasm: the same texture measure works, at a
  slightly larger scale.
* ``fluorescence``: the paper's confocal pipeline: subtract the mean background, threshold at a
  fraction of each cell's maximum, dilate, fill holes, erode, smooth (see :mod:`contact`).
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy import ndimage as ndi

from cellwet import CellwetError
from cellwet.analysis import make_callable
from cellwet.analysis.contact import fluorescence_mask, noise_level

MODALITIES = ("dic", "phase", "fluorescence")
DIC_METHODS = ("reconstruct", "texture")
DEFAULT_DIC_METHOD = "reconstruct"
# the shear direction of the bundled renderer (degrees from the image's +x axis, the column index,
# towards +y, the row index); the paper does not state its microscope's: a lab sets its own
DEFAULT_SHEAR_ANGLE_DEG = 45.0


def gaussian(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur (OpenCV, float32, reflecting borders). Wide kernels (sigma > 8 px) are
    applied on an area-downsampled copy and interpolated back, which is exact to the scale of the
    background it estimates and an order of magnitude faster."""
    import cv2

    a = np.asarray(image, dtype=np.float32)
    if sigma_px > 8 and min(a.shape) >= 64:
        f = max(2, int(sigma_px // 4))
        small = cv2.resize(a, (max(1, a.shape[1] // f), max(1, a.shape[0] // f)),
                           interpolation=cv2.INTER_AREA)
        small = cv2.GaussianBlur(small, (0, 0), sigma_px / f, borderType=cv2.BORDER_REFLECT)
        return cv2.resize(small, (a.shape[1], a.shape[0]), interpolation=cv2.INTER_LINEAR)
    return cv2.GaussianBlur(a, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill the holes of a binary mask (background not connected to the border), by a flood fill
    of the padded background."""
    import cv2

    m = np.pad(mask.astype(np.uint8), 1)
    flood = m.copy()
    ff = np.zeros((m.shape[0] + 2, m.shape[1] + 2), np.uint8)
    cv2.floodFill(flood, ff, (0, 0), 1)
    return (m | (flood == 0))[1:-1, 1:-1].astype(bool)


def flatten_background(image: np.ndarray, *, pixel_size_um: float, scale_um: float = 30.0) -> np.ndarray:
    """Subtract a Gaussian-smoothed background of ``scale_um`` and divide by the global std."""
    a = np.asarray(image, dtype=np.float32)
    d = a - gaussian(a, scale_um / pixel_size_um)
    s = float(d.std())
    return d / s if s > 0 else d


def local_std(image: np.ndarray, *, sigma_px: float) -> np.ndarray:
    """sqrt(G*(I^2) - (G*I)^2): the local standard deviation at scale sigma."""
    a = np.asarray(image, dtype=np.float32)
    m = gaussian(a, sigma_px)
    m2 = gaussian(a * a, sigma_px)
    return np.sqrt(np.clip(m2 - m * m, 0, None))


def _otsu(values: np.ndarray) -> float:
    from skimage.filters import threshold_otsu

    v = values[np.isfinite(values)]
    if v.size == 0 or v.max() == v.min():
        return float("inf")
    return float(threshold_otsu(v))


def texture_threshold(texture: np.ndarray, *, threshold_scale: float = 1.0,
                      n_mad: float = 6.0) -> float:
    """Otsu's threshold of the texture, unless the histogram has no second mode.

    Otsu splits any histogram in two, so on a frame of background alone (no cells, or one small
    cell) it splits the noise into hundreds of objects. Such a split lands at the median
    (within half a MAD of it: measured 0.2 MAD on noise, 1-1.6 on the dense real phase-contrast
    sets, 8-37 on frames with cells); there the threshold is raised to the level the background
    reaches, ``median + n_mad * 1.4826 MAD``.
    """
    v = texture[np.isfinite(texture)]
    otsu = _otsu(v)
    thr = otsu * threshold_scale
    med, mad = noise_level(v)
    if np.isfinite(thr) and abs(otsu - med) < 0.5 * mad:
        thr = max(thr, med + n_mad * mad)
    return thr


def texture_mask(image: np.ndarray, *, pixel_size_um: float, texture_um: float,
                 min_area_um2: float, threshold_scale: float = 1.0) -> np.ndarray:
    """Foreground by local texture: flatten, local std, Otsu (times ``threshold_scale``) but
    raised on a frame of background alone (:func:`texture_threshold`), fill holes, open, remove
    small objects."""
    from skimage import morphology

    flat = flatten_background(image, pixel_size_um=pixel_size_um)
    tex = local_std(flat, sigma_px=max(texture_um / pixel_size_um, 0.7))
    import cv2

    thr = texture_threshold(tex, threshold_scale=threshold_scale)
    mask = fill_holes(tex > thr)
    r = max(1, int(round(0.5 * texture_um / pixel_size_um)))
    se = morphology.disk(r).astype(np.uint8)
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, se).astype(bool)
    mask = fill_holes(mask)
    min_px = max(1, int(min_area_um2 / pixel_size_um ** 2))
    return morphology.remove_small_objects(mask, max_size=min_px - 1) if min_px > 1 else mask


# Watershed markers at least this many cell diameters apart. Two cells' centres are rarely closer
# than 0.7 d; at 0.5 d an elongated cell (aspect 1.4) often got two markers and was cut in two.
# Measured on the bundled synthetic DIC (README): raw-track link agreement 93.7% -> 96.1%, F1 the
# same; on the real phase-contrast sets F1 0.24/0.32/0.16 -> 0.23/0.32/0.20 (T98G), 0.35 -> 0.34.
MARKER_SPACING = 0.7


def split_touching(mask: np.ndarray, *, pixel_size_um: float, cell_diameter_um: float) -> np.ndarray:
    """Label a mask, splitting touching cells by a watershed on the distance transform with
    markers at least ``MARKER_SPACING * cell_diameter_um`` apart."""
    import cv2
    from skimage.feature import peak_local_max
    from skimage.segmentation import watershed

    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    radius_px = 0.5 * cell_diameter_um / pixel_size_um
    min_dist = max(1, int(MARKER_SPACING * cell_diameter_um / pixel_size_um))
    lab0, _ = ndi.label(mask)
    peaks = peak_local_max(dist, min_distance=min_dist, labels=lab0, exclude_border=False,
                           threshold_abs=0.2 * radius_px)
    markers = np.zeros(mask.shape, dtype=np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    # objects without a peak keep a label of their own
    lab = watershed(-dist, markers, mask=mask) if len(peaks) else lab0
    missing = mask & (lab == 0)
    if missing.any():
        extra, n = ndi.label(missing)
        lab = np.where(missing, extra + lab.max(), lab)
    return _relabel(lab)


def reconstruct_thickness(image: np.ndarray, *, pixel_size_um: float,
                          shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG, regularisation_um: float = 10.0,
                          background_um: float = 30.0) -> np.ndarray:
    """The optical thickness of a DIC frame, integrated back from its shear relief.

    A DIC image is, to first order, the derivative of the optical path length along the shear axis
    ``s = (cos theta, sin theta)`` (theta = ``shear_angle_deg`` from the image's +x axis, the column
    index, towards +y, the row index) on an uneven illumination ``b``:

    ``I(r) = I0 b(r) (1 + k d OPL / ds)``

    1. Flattening: ``g = I / B - 1 ~ k dOPL/ds`` with ``B`` the image smoothed over
       ``background_um`` (:func:`gaussian`); then each row's median and each column's median are
       subtracted (near the image's edges the smoothed background misses a gradient, and the
       integration below turns an offset at an edge into a band).
    2. Integration along s, regularised (Tikhonov): ``O`` minimises
       ``|| dO/ds - g ||^2 + mu || O ||^2`` with ``mu = 1 / l^2``, ``l = regularisation_um``. In
       Fourier space ``d/ds -> D = i (k_x cos theta + k_y sin theta)`` (k in rad/um) and

       ``O^ = g^ conj(D) / (|D|^2 + mu)``,

       so ``O = k OPL`` high-passed along the shear axis with the transfer function
       ``k_s^2 / (k_s^2 + mu)``, ``k_s = k . s``: structures longer than about ``l`` along s (the
       background, the streaks that integrated noise makes, every frequency with ``k_s ~ 0``)
       are suppressed; a cell a few um across keeps most of its thickness. The frame is
       zero-padded by ``2 l`` on each side so the FFT does not wrap one edge onto the other.

    Parameters
    ----------
    image : 2D array
        The DIC frame (intensities; the input is not modified).
    pixel_size_um : float
    shear_angle_deg : float
        The microscope's shear direction (default 45 degrees: the bundled renderer's; the paper
        does not state its microscope's). A wrong angle integrates across the relief instead of
        along it.
    regularisation_um : float
        ``l``: the longest structure along the shear axis that is kept (about a cell's size).
    background_um : float
        The smoothing scale of the illumination.

    Returns
    -------
    2D float64 array
        ``k OPL`` in um of optical path times the (unknown) DIC gain ``k``; the background is
        about 0 and cells are positive.
    """
    a = np.asarray(image, dtype=np.float64)
    bg = gaussian(a, background_um / pixel_size_um).astype(np.float64)
    if bg.min() > 0:
        g = a / bg - 1.0
    else:  # not an intensity image (e.g. already background-subtracted): subtract instead
        g = a - bg
    g = g - np.median(g, axis=1, keepdims=True)
    g = g - np.median(g, axis=0, keepdims=True)
    ny, nx = g.shape
    pad = int(np.ceil(2 * regularisation_um / pixel_size_um))
    padded = np.pad(g, pad, mode="constant")
    ky = 2 * np.pi * np.fft.fftfreq(padded.shape[0], d=pixel_size_um)[:, None]
    kx = 2 * np.pi * np.fft.rfftfreq(padded.shape[1], d=pixel_size_um)[None, :]
    th = np.deg2rad(shear_angle_deg)
    d = 1j * (kx * np.cos(th) + ky * np.sin(th))
    transfer = np.conj(d) / (np.abs(d) ** 2 + 1.0 / regularisation_um ** 2)
    o = np.fft.irfft2(np.fft.rfft2(padded) * transfer, s=padded.shape)
    return o[pad:pad + ny, pad:pad + nx]


def thickness_mask(thickness: np.ndarray, *, pixel_size_um: float, cell_diameter_um: float,
                   min_area_um2: float, n_sigma: float = 3.0, seed_sigma: float = 6.0) -> np.ndarray:
    """Cells in a reconstructed thickness (:func:`reconstruct_thickness`, smoothed), by hysteresis:
    pixels more than ``n_sigma`` noise levels (:func:`noise_level`) above the background, holes
    filled, opened with a disk of ``0.1 cell_diameter_um``, objects under ``min_area_um2``
    removed, and only the objects that reach ``seed_sigma`` noise levels kept. On noise alone the
    smoothed reconstruction's maximum is 3.3-4.8 noise levels (20 frames of 90 x 200 px; 4.4 on
    1024 x 1024 px); the bundle's cells peak at 18.8 (median), 99% of them above 7.2."""
    import cv2
    from skimage import morphology

    med, sigma = noise_level(thickness)
    if not sigma > 0:
        return np.zeros(thickness.shape, dtype=bool)
    mask = fill_holes(thickness > med + n_sigma * sigma)
    r = max(1, int(round(0.1 * cell_diameter_um / pixel_size_um)))
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN,
                            morphology.disk(r).astype(np.uint8)).astype(bool)
    mask = fill_holes(mask)
    min_px = max(1, int(min_area_um2 / pixel_size_um ** 2))
    if min_px > 1:
        mask = morphology.remove_small_objects(mask, max_size=min_px - 1)
    lab, n = ndi.label(mask)
    if not n:
        return mask
    peak = ndi.maximum(thickness, lab, index=np.arange(1, n + 1))
    return np.concatenate([[False], peak > med + seed_sigma * sigma])[lab]


def split_by_thickness(mask: np.ndarray, thickness: np.ndarray, *, h: float) -> np.ndarray:
    """Label a mask, splitting touching cells by a watershed on ``-thickness`` from markers at
    its h-maxima (maxima at least ``h`` above the saddle to any higher one). Two touching cells
    show two thickness maxima with a saddle between them; one long smooth cell has one, where a
    distance-transform watershed puts several markers along its ridge. Each connected object is
    split on its own bounding box (the h-maxima transform sorts every pixel it is given)."""
    from skimage.morphology import h_maxima
    from skimage.segmentation import watershed

    lab0, _ = ndi.label(mask)
    out = np.zeros(mask.shape, dtype=np.int32)
    top = 0
    for i, sl in enumerate(ndi.find_objects(lab0), start=1):
        obj = lab0[sl] == i
        t = np.where(obj, thickness[sl], thickness[sl][obj].min())
        markers, n = ndi.label(h_maxima(t, h).astype(bool) & obj)
        lab = watershed(-t, markers, mask=obj) if n > 1 else obj.astype(np.int32)
        lab = np.where(obj & (lab == 0), lab.max() + 1, lab)  # a pixel no marker reached
        out[sl] = np.where(obj, lab + top, out[sl])
        top = int(out[sl].max())
    return _relabel(out)


# a reconstruction with more excess below the background than above it has its cells negative:
# integrated against the shear direction. Measured per frame at the right axis: 0.16-0.39 on the
# bundle's model cells (30 frames), 0.77-0.79 on the tests' sharp-edged discs (their rims ring);
# at the reversed axis (225 deg for 45) 2.55-6.2 and 1.26-1.30, at -45 deg >= 1.09 and 1.01-1.02.
# Across the relief (0, 90, 135 deg) the discs give 0.93-0.99 and the bundle 0.26-0.92: no ratio
# tells those from a right axis on every kind of image, so they are not caught
WRONG_AXIS_RATIO = 1.0


def check_shear_axis(thickness: np.ndarray, *, shear_angle_deg: float) -> None:
    r"""Refuse a reconstruction integrated against the shear direction.

    Cells only add optical thickness, so along the right axis the reconstruction's excess above
    the background outweighs its excess below it (ringing at sharp cell edges adds some below);
    integrated against the shear direction (the angle off by 180 deg, or a prism set the other way)
    the cells come out negative. With m, sigma the background and noise (:func:`noise_level`) the
    frame is refused when

    .. math:: \sum (m - 3\sigma - O)_+ > r \sum (O - m - 3\sigma)_+,
       \qquad r = 1 \ (\texttt{WRONG\_AXIS\_RATIO}),

    judged only when the frame has a signal beyond 6 sigma (a cell's seed, :func:`thickness_mask`;
    noise alone does not reach it). An axis across the relief (off by 45-90 deg) is not caught:
    on some images it gives the same ratio as a right one (docs/synthetic-experiment.md)."""
    med, sigma = noise_level(thickness)
    if not sigma > 0:
        return
    if float(np.max(np.abs(thickness - med))) <= 6 * sigma:  # noise alone peaks at 3.3-4.8 sigma
        return
    above = float(np.clip(thickness - med - 3 * sigma, 0, None).sum())
    below = float(np.clip(med - 3 * sigma - thickness, 0, None).sum())
    if below > WRONG_AXIS_RATIO * above:
        raise CellwetError(
            f"shear_angle_deg = {shear_angle_deg:g}: the DIC reconstruction lies more below the background than "
            f"above it (excess below / above = {below / max(above, 1e-300):.2f}: the cells come out negative), but "
            "cells only add optical thickness: the shear direction is likely reversed; set --shear-angle-deg "
            "(a config's [dic] shear_angle_deg) to the microscope's shear direction, or use --dic-method texture")


def dic_reconstruct_labels(image: np.ndarray, *, pixel_size_um: float, cell_diameter_um: float,
                           min_area_um2: float, shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG,
                           split: bool = True) -> np.ndarray:
    """``dic_method="reconstruct"``: :func:`reconstruct_thickness` (regularisation length the
    cell diameter), smoothed by a Gaussian of ``0.1 cell_diameter_um``, :func:`thickness_mask`
    at 3 noise levels, and :func:`split_by_thickness` on the thickness smoothed further (by
    ``0.15 cell_diameter_um``: maxima of cell size, not of the noise) with ``h`` one noise level."""
    o = reconstruct_thickness(image, pixel_size_um=pixel_size_um, shear_angle_deg=shear_angle_deg,
                              regularisation_um=cell_diameter_um)
    o = ndi.gaussian_filter(o, 0.1 * cell_diameter_um / pixel_size_um)
    check_shear_axis(o, shear_angle_deg=shear_angle_deg)
    mask = thickness_mask(o, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                          min_area_um2=min_area_um2)
    if not mask.any():
        return np.zeros(o.shape, dtype=np.int32)
    if not split:
        return _relabel(ndi.label(mask)[0])
    return split_by_thickness(mask, ndi.gaussian_filter(o, 0.15 * cell_diameter_um / pixel_size_um),
                              h=noise_level(o)[1])


def _relabel(lab: np.ndarray) -> np.ndarray:
    from skimage.segmentation import relabel_sequential

    return relabel_sequential(lab.astype(np.int32))[0]


def segment(image: np.ndarray, *, modality: str, pixel_size_um: float,
            cell_diameter_um: float = 10.0, split: bool = True, dic_method: str = DEFAULT_DIC_METHOD,
            shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG) -> np.ndarray:
    """Label the cells of one frame.

    Parameters
    ----------
    image : 2D array
    modality : "dic", "phase" or "fluorescence"
    pixel_size_um : float
    cell_diameter_um : float
        Typical cell diameter: sets the minimum object area (``0.1 * pi d^2 / 4``), the
        texture scale, the watershed marker spacing and the thickness reconstruction's
        regularisation length.
    split : bool
        Split touching cells with a watershed.
    dic_method : "reconstruct" or "texture"
        ``modality="dic"`` only: integrate the shear relief back to a thickness
        (:func:`dic_reconstruct_labels`) or threshold its local texture (:func:`texture_mask`).
    shear_angle_deg : float
        ``dic_method="reconstruct"``: the microscope's shear direction, degrees from the image's
        +x (column) axis towards +y (row).
    """
    if modality not in MODALITIES:
        raise CellwetError(f"modality {modality!r}: expected one of {MODALITIES}")
    check_dic_options(dic_method, shear_angle_deg)
    a = np.asarray(image)
    if a.ndim != 2:
        raise CellwetError(f"segment: expected a 2D frame, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise CellwetError("segment: frame holds NaN or infinite values")
    if a.max() == a.min():
        return np.zeros(a.shape, dtype=np.int32)  # an empty frame: no cells
    min_area = 0.1 * np.pi * cell_diameter_um ** 2 / 4
    if modality == "dic" and dic_method == "reconstruct":
        return dic_reconstruct_labels(a, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um,
                                      min_area_um2=min_area, shear_angle_deg=shear_angle_deg, split=split)
    if modality == "fluorescence":
        mask = fluorescence_mask(a, pixel_size_um=pixel_size_um, min_area_um2=min_area)
    else:
        texture_um = 0.1 * cell_diameter_um if modality == "dic" else 0.15 * cell_diameter_um
        mask = texture_mask(a, pixel_size_um=pixel_size_um, texture_um=max(texture_um, pixel_size_um),
                            min_area_um2=min_area)
    if not mask.any():
        return np.zeros(a.shape, dtype=np.int32)
    if split:
        return split_touching(mask, pixel_size_um=pixel_size_um, cell_diameter_um=cell_diameter_um)
    return _relabel(ndi.label(mask)[0])


def check_dic_options(dic_method, shear_angle_deg) -> None:
    """Refuse an unknown DIC method or a shear angle that is not a finite number."""
    if dic_method not in DIC_METHODS:
        raise CellwetError(f"dic_method {dic_method!r}: expected one of {', '.join(DIC_METHODS)}")
    if isinstance(shear_angle_deg, (bool, np.bool_)) or not isinstance(shear_angle_deg, numbers.Real) \
            or not np.isfinite(shear_angle_deg):
        raise CellwetError(f"shear_angle_deg: expected a finite number of degrees, got {shear_angle_deg!r}")


DIC_OPTIONS = ("dic_method", "shear_angle_deg")


def dic_option_conflict(given, *, modality: str, segmenter: str | None, masks: bool = False,
                        dic_method: str | None = None) -> tuple[str, str] | None:
    """The first of the DIC segmentation options ``given`` (names from :data:`DIC_OPTIONS`) that
    would do nothing, and why: ``"masks"`` (masks replace the segmentation), ``"modality"`` (not
    ``dic``), ``"segmenter"`` (not the classical one) or ``"texture"`` (a shear angle with the
    texture method); None if all apply. Callers word the refusal in their own terms (a CLI flag,
    a config key)."""
    for k in (k for k in DIC_OPTIONS if k in given):
        if masks:
            return k, "masks"
        if modality != "dic":
            return k, "modality"
        if segmenter not in (None, "classical"):
            return k, "segmenter"
    if dic_method == "texture" and "shear_angle_deg" in given:
        return "shear_angle_deg", "texture"
    return None


def match_instances(pred: np.ndarray, truth: np.ndarray, *, iou_threshold: float = 0.5) -> dict:
    """Per-object quality: F1 at an IoU threshold and mean IoU of matched truth objects.

    Each truth object is matched to the predicted object of highest IoU (one-to-one for
    IoU > 0.5, which is unique). Returns precision, recall, f1, mean_iou (over all truth
    objects, unmatched counting 0), n_pred, n_true.
    """
    p = np.asarray(pred).ravel().astype(np.int64)
    t = np.asarray(truth).ravel().astype(np.int64)
    n_p, n_t = int(p.max()), int(t.max())
    if n_t == 0 or n_p == 0:
        return dict(precision=0.0, recall=0.0, f1=0.0, mean_iou=0.0, n_pred=n_p, n_true=n_t)
    inter = np.bincount(t * (n_p + 1) + p, minlength=(n_t + 1) * (n_p + 1)).reshape(n_t + 1, n_p + 1)
    area_t = inter.sum(axis=1)
    area_p = inter.sum(axis=0)
    union = area_t[:, None] + area_p[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(union > 0, inter / union, 0.0)[1:, 1:]
    # drop truth/pred ids that do not occur
    iou = iou[area_t[1:] > 0][:, area_p[1:] > 0]
    best = iou.max(axis=1)
    tp = int((best > iou_threshold).sum())
    npred = iou.shape[1]
    ntrue = iou.shape[0]
    prec = tp / npred if npred else 0.0
    rec = tp / ntrue if ntrue else 0.0
    f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
    return dict(precision=prec, recall=rec, f1=f1, mean_iou=float(best.mean()), n_pred=npred,
                n_true=ntrue)


make_callable(__name__)  # the module is also the call of its name (cellwet.analysis.api)
