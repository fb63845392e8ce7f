"""A segmenter a lab trains on a few annotated frames: a pixel classifier on multiscale features (as
ilastik does) with a random forest, then a seeded watershed that separates touching cells.

Training (:func:`train`): each image is normalised (its 1st-99th percentile to 0-1) and rescaled to
the model's pixel size; :func:`skimage.feature.multiscale_basic_features` gives per pixel the
Gaussian-smoothed intensity, gradient magnitude and Hessian eigenvalues at scales ``sigma =
sigma_min_um ... sigma_max_um`` (in um, so the features mean the same at any pixel size), and with
``local_std`` the local standard deviation ``sqrt(G_s * I^2 - (G_s * I)^2)`` at the same scales
(label-free cells are textured, the background flat); optionally (off by default: cross-validation
did not pick them) differences of Gaussians (``dog``) and bright/dark ridges with the structure
tensor's eigenvalues (``ridges``), and augmented training copies (``augment``: flips, 90-degree
rotations, mild gamma and contrast). Each pixel of an instance mask is labelled
background (0), cell interior (1) or cell boundary (2: the object's pixels within ``boundary_um`` of
another label), and a random forest learns the class from the features on a class-balanced random
sample of pixels.

Prediction (:func:`predict_labels`): the class probabilities ``p_0, p_1, p_2`` per pixel (smoothed
by a Gaussian of ``smooth_px`` working pixels when the model was trained with one); cells are the
pixels with ``p_1 + p_2 > 1/2`` (holes filled with ``fill_holes``); seeds are the connected regions
with ``p_1 > seed_threshold`` (0.6; models from before it: 1/2) larger than ``seed_fraction`` of
the median training cell, or with ``markers="distance"`` the h-maxima of those regions' distance
transform (h = ``h_fraction`` of the median cell's radius; the distance over that radius is then
subtracted from the surface); a watershed of ``p_2 - p_1`` from the seeds within the cell pixels
draws the boundaries between touching cells; objects smaller than ``min_area_fraction`` of the
median training cell are dropped.

A model folder holds ``model.joblib`` (the forest) and ``model.json`` (features, pixel size,
training files and their sha256, library versions).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

from cellwet import CellwetError, __version__

MODEL_FILE = "model.joblib"
MODEL_JSON = "model.json"
CLASSES = ("background", "interior", "boundary")
# the pixel size of an image may differ from the model's by this factor at most (it is rescaled)
MAX_RESCALE = 4.0
# watershed seeds: the connected regions of p_interior > 1/2, or the h-maxima of their distance transform
MARKERS = ("interior", "distance")


def normalise(image: np.ndarray) -> np.ndarray:
    """float32 copy of ``image`` with its 1st and 99th percentiles at 0 and 1."""
    a = np.asarray(image, dtype=np.float32)
    lo, hi = np.percentile(a, [1, 99])
    return (a - lo) / (hi - lo) if hi > lo else a - lo


def features(image: np.ndarray, *, pixel_size_um: float, feature_params: dict) -> np.ndarray:
    """Per-pixel multiscale features (Y x X x F, float32) of a normalised image at the model's
    pixel size."""
    from skimage.feature import multiscale_basic_features

    fp = feature_params
    s_min, s_max = max(0.5, fp["sigma_min_um"] / pixel_size_um), fp["sigma_max_um"] / pixel_size_um
    f = multiscale_basic_features(image, intensity=True, edges=True, texture=True, sigma_min=s_min,
                                  sigma_max=s_max, num_sigma=fp["num_sigma"], workers=1).astype(np.float32)
    a = np.asarray(image, dtype=np.float32)
    sigmas = np.logspace(np.log2(s_min), np.log2(s_max), fp["num_sigma"], base=2)
    extra = []
    # the image smoothed at each scale, for the local std and the differences of Gaussians
    g = [ndi.gaussian_filter(a, s, mode="reflect") for s in sigmas] \
        if fp.get("local_std", False) or fp.get("dog", False) else []
    if fp.get("local_std", False):  # models from before local_std: none of the extra features
        # local standard deviation sqrt(G_s * a^2 - (G_s * a)^2) at the same scales: label-free cells
        # are textured, the background flat
        for s, m in zip(sigmas, g):
            extra.append(np.sqrt(np.maximum(ndi.gaussian_filter(a * a, s, mode="reflect") - m * m, 0)))
    if fp.get("dog", False):  # difference of Gaussians between consecutive scales (band-pass)
        extra += [g[i] - g[i + 1] for i in range(len(g) - 1)]
    if fp.get("ridges", False):
        # bright and dark ridges (the phase halo, the gaps between cells): sato's tubeness at the
        # smaller half of the scales; the structure tensor's eigenvalues (orientation-free texture)
        from skimage.feature import structure_tensor, structure_tensor_eigenvalues
        from skimage.filters import sato

        small = sigmas[: max(1, (len(sigmas) + 1) // 2)]
        for black in (False, True):
            extra += [sato(a, sigmas=[s], black_ridges=black, mode="reflect").astype(np.float32) for s in small]
        for s in small:
            ev = structure_tensor_eigenvalues(structure_tensor(a, sigma=s, mode="reflect", order="rc"))
            extra += [ev[0].astype(np.float32), ev[1].astype(np.float32)]
    if not extra:
        return f
    return np.concatenate([f, np.stack(extra, axis=-1)], axis=-1)


def augmented(image: np.ndarray, labels: np.ndarray, rng: np.random.Generator, copies: int) -> list:
    """``copies`` versions of a normalised training image and its labels: the original, then each
    with a random flip / 90-degree rotation and a mild random gamma (0.8-1.25) and contrast
    (0.9-1.1) change of the normalised intensity."""
    out = [(image, labels)]
    for _ in range(copies - 1):
        k, flip = int(rng.integers(4)), bool(rng.integers(2))
        a, m = np.rot90(image, k), np.rot90(labels, k)
        if flip:
            a, m = a[:, ::-1], m[:, ::-1]
        gamma = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
        lo = float(a.min())
        a = lo + (np.maximum(a - lo, 0) ** gamma) * float(rng.uniform(0.9, 1.1))
        out.append((np.ascontiguousarray(a, dtype=np.float32), np.ascontiguousarray(m)))
    return out


def pixel_classes(labels: np.ndarray, *, boundary_px: int) -> np.ndarray:
    """0 background, 1 interior, 2 boundary (object pixels within ``boundary_px`` of another label,
    background included) of an instance label image."""
    from skimage.segmentation import find_boundaries

    lab = np.asarray(labels)
    edge = find_boundaries(lab, mode="inner")
    if boundary_px > 1:
        edge = ndi.binary_dilation(edge, iterations=boundary_px - 1) & (lab > 0)
    out = (lab > 0).astype(np.uint8)
    out[edge] = 2
    return out


def _rescale(image: np.ndarray, factor: float) -> np.ndarray:
    """A float image resized by ``factor`` (area averaging down, linear up)."""
    import cv2

    if abs(factor - 1) < 1e-6:
        return image
    h, w = image.shape
    size = (max(1, int(round(w * factor))), max(1, int(round(h * factor))))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)


def resize_labels(labels: np.ndarray, shape: tuple) -> np.ndarray:
    """Nearest-neighbour resize of a label image to ``shape`` (pixel centres mapped; ids kept)."""
    lab = np.asarray(labels)
    if lab.shape == tuple(shape):
        return lab
    rows = np.minimum(((np.arange(shape[0]) + 0.5) * lab.shape[0] / shape[0]).astype(int), lab.shape[0] - 1)
    cols = np.minimum(((np.arange(shape[1]) + 0.5) * lab.shape[1] / shape[1]).astype(int), lab.shape[1] - 1)
    return lab[np.ix_(rows, cols)]


def to_work_scale(image: np.ndarray, *, pixel_size_um: float, meta: dict, what: str) -> np.ndarray:
    """The normalised image at the model's working pixel size; refused in one line when its pixel
    size is more than :data:`MAX_RESCALE` times from the training pixel size."""
    ratio = pixel_size_um / meta["pixel_size_um"]
    if not (1 / MAX_RESCALE <= ratio <= MAX_RESCALE):
        raise CellwetError(f"{what}: pixel size {pixel_size_um:g} um, the segmenter was trained at "
                           f"{meta['pixel_size_um']:g} um: more than {MAX_RESCALE:g}x apart to rescale; "
                           "train a model at this pixel size")
    return _rescale(normalise(image), pixel_size_um / meta["work_pixel_size_um"])


def train(images: list, masks: list, *, pixel_size_um: float, rng: np.random.Generator,
          sigma_min_um: float | None = None, sigma_max_um: float | None = None, num_sigma: int = 5,
          boundary_um: float | None = None, cell_px: float | None = 32.0, samples_per_class: int = 20000,
          n_estimators: int = 150, max_depth: int = 24, seed_fraction: float = 0.1,
          min_area_fraction: float = 0.2, smooth_px: float = 1.5, local_std: bool = True,
          markers: str = "interior", h_fraction: float = 0.3, fill_holes: bool = False,
          seed_threshold: float = 0.6, sigma_max_cells: float = 1 / 3, boundary_cells: float = 1 / 25,
          dog: bool = False, ridges: bool = False, augment: int = 1):
    """Fit the pixel classifier on images and their instance masks (same shapes, one pixel size).

    The classifier works at the pixel size where ``d`` spans ``cell_px`` pixels, or the images'
    own when that is finer (large cells are segmented on a downsampled copy: the same boundaries,
    several times faster). Scales default from the median training cell's equivalent diameter ``d``: features from
    ``d/20`` (at least 1 px) to ``d/3`` (at least 8 px), boundary width ``max(1 px, d/25)``.
    These scales, the local-std features, the forest (150 trees, depth 24), the probability
    smoothing (1.5 working px), the seed threshold (p_interior > 0.6) and the watershed's seed and
    size fractions (0.1, 0.2) were chosen by
    cross-validation within the training annotations of the real sets
    (:func:`cellwet.analysis.quality.cross_validate_trained`), never on their evaluation frames
    (docs/analysis.md); ``dog``, ``ridges``, ``augment`` (copies per image sharing its pixel
    sample), ``sigma_max_cells`` and ``boundary_cells`` (fractions of ``d``) were tried there and
    left at values that add nothing. Returns
    ``(forest, meta)``; ``meta`` is what model.json records besides files and versions."""
    from sklearn.ensemble import RandomForestClassifier

    if len(images) != len(masks) or not images:
        raise CellwetError(f"train-segmenter: {len(images)} image(s) and {len(masks)} mask(s); expected "
                           "one mask per image, at least one")
    areas = []
    for m in masks:
        counts = np.bincount(np.asarray(m).ravel().astype(np.int64))[1:]
        areas += list(counts[counts > 0])
    if not areas:
        raise CellwetError("train-segmenter: the masks hold no objects (expected labelled cells, 0 = background)")
    median_area_um2 = float(np.median(areas)) * pixel_size_um ** 2
    d_um = 2 * np.sqrt(median_area_um2 / np.pi)
    work = float(max(pixel_size_um, d_um / cell_px) if cell_px else pixel_size_um)
    if markers not in MARKERS:
        raise CellwetError(f"train-segmenter: markers {markers!r}; expected one of {', '.join(MARKERS)}")
    fp = dict(sigma_min_um=float(sigma_min_um or max(work, d_um / 20)),
              sigma_max_um=float(sigma_max_um or max(8 * work, d_um * sigma_max_cells)), num_sigma=int(num_sigma),
              local_std=bool(local_std))
    if dog:  # recorded only when on: an older cellwet reads the model as before
        fp["dog"] = True
    if ridges:
        fp["ridges"] = True
    bpx = max(1, int(round((boundary_um or max(work, d_um * boundary_cells)) / work)))
    copies = max(1, int(augment))
    meta0 = dict(pixel_size_um=float(pixel_size_um), work_pixel_size_um=work)
    X, y = [], []
    for img, m in zip(images, masks):
        a = to_work_scale(img, pixel_size_um=pixel_size_um, meta=meta0, what="training image")
        # with augment > 1 the image's sample is shared by its copies (the same training size)
        per_copy = int(np.ceil(samples_per_class / copies))
        for a, lab in augmented(a, resize_labels(m, a.shape), rng, copies):
            f = features(a, pixel_size_um=work, feature_params=fp)
            cls = pixel_classes(lab, boundary_px=bpx).ravel()
            f = f.reshape(-1, f.shape[-1])
            for c in range(len(CLASSES)):
                idx = np.flatnonzero(cls == c)
                if idx.size > per_copy:
                    idx = rng.choice(idx, per_copy, replace=False)
                X.append(f[idx])
                y.append(np.full(idx.size, c, np.uint8))
    X, y = np.concatenate(X), np.concatenate(y)
    forest = RandomForestClassifier(n_estimators=n_estimators, max_depth=max_depth, n_jobs=1,
                                    class_weight="balanced", random_state=int(rng.integers(2 ** 31)))
    forest.fit(X, y)
    meta = dict(classes=list(CLASSES), **meta0, features=dict(
        function="skimage.feature.multiscale_basic_features", intensity=True, edges=True, texture=True,
        normalisation="1st-99th percentile to 0-1", **fp), boundary_px=bpx,
        median_cell_area_um2=median_area_um2, seed_fraction=seed_fraction,
        min_area_fraction=min_area_fraction, smooth_px=float(smooth_px), markers=markers,
        h_fraction=float(h_fraction), fill_holes=bool(fill_holes), seed_threshold=float(seed_threshold),
        augment=copies,
        n_training_pixels=int(len(y)), forest=dict(n_estimators=n_estimators, max_depth=max_depth))
    return forest, meta


def probabilities(forest, meta: dict, image: np.ndarray, *, pixel_size_um: float,
                  what: str = "image") -> np.ndarray:
    """Class probabilities (Y x X x 3, float32) at the model's working pixel size."""
    a = to_work_scale(image, pixel_size_um=pixel_size_um, meta=meta, what=what)
    f = features(a, pixel_size_um=meta["work_pixel_size_um"], feature_params=meta["features"])
    p = forest.predict_proba(f.reshape(-1, f.shape[-1])).astype(np.float32)
    return p.reshape(a.shape + (p.shape[1],))


def labels_from_probabilities(p: np.ndarray, *, meta: dict) -> np.ndarray:
    """Seeded watershed of the class probabilities into an instance label image (int32)."""
    from skimage.segmentation import relabel_sequential, watershed

    px2 = meta["work_pixel_size_um"] ** 2
    cell_px = meta["median_cell_area_um2"] / px2
    sm = float(meta.get("smooth_px", 0.0))
    if sm > 0:  # smoothed probabilities: fewer fragments from pixel-wise noise
        p = np.stack([ndi.gaussian_filter(p[..., c], sm) for c in range(p.shape[-1])], axis=-1)
    fg = (p[..., 1] + p[..., 2]) > 0.5
    if meta.get("fill_holes", False):
        fg = ndi.binary_fill_holes(fg)
    seeds, n = ndi.label(p[..., 1] > float(meta.get("seed_threshold", 0.5)))
    if n:  # interior regions smaller than seed_fraction of the median cell seed nothing
        sizes = np.bincount(seeds.ravel())
        small = sizes < max(1.0, meta["seed_fraction"] * cell_px)
        small[0] = False
        seeds[small[seeds]] = 0
    surface = p[..., 2] - p[..., 1]
    if meta.get("markers", "interior") == "distance" and seeds.any():
        # split touching cells whose interiors touch too: one seed per h-maximum of the interior's
        # distance transform (h = h_fraction of the median cell's radius), the distance in the surface
        from skimage.morphology import h_maxima

        radius_px = np.sqrt(cell_px / np.pi)
        dist = ndi.distance_transform_edt(seeds > 0)
        seeds = ndi.label(h_maxima(dist, max(1.0, meta.get("h_fraction", 0.3) * radius_px)) & (seeds > 0))[0]
        surface = surface - dist / radius_px
    if not seeds.any():
        return np.zeros(p.shape[:2], np.int32)
    lab = watershed(surface, seeds, mask=fg)
    sizes = np.bincount(lab.ravel())
    drop = sizes < meta["min_area_fraction"] * cell_px
    drop[0] = False
    lab[drop[lab]] = 0
    return relabel_sequential(lab.astype(np.int32))[0]


def predict_labels(model: tuple, image: np.ndarray, *, pixel_size_um: float, what: str = "image") -> np.ndarray:
    """Instance labels (int32, the image's shape) of one frame by a model from :func:`load_model`."""
    forest, meta = model
    a = np.asarray(image)
    if a.ndim != 2:
        raise CellwetError(f"{what}: expected a 2D frame, got shape {a.shape}")
    if a.max() == a.min():
        return np.zeros(a.shape, np.int32)
    p = probabilities(forest, meta, a, pixel_size_um=pixel_size_um, what=what)
    lab = labels_from_probabilities(p, meta=meta)
    if lab.shape != a.shape:
        from skimage.segmentation import relabel_sequential

        lab = relabel_sequential(resize_labels(lab, a.shape))[0]
    return lab


def save_model(folder: Path, forest, meta: dict) -> None:
    """Write model.joblib and model.json into ``folder`` (an OutDir's staging folder)."""
    import joblib

    folder = Path(folder)
    joblib.dump(forest, folder / MODEL_FILE, compress=3)
    (folder / MODEL_JSON).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")


def read_model_json(folder: str | Path) -> dict:
    folder = Path(folder)
    f = folder / MODEL_JSON
    if not folder.is_dir() or not f.is_file() or not (folder / MODEL_FILE).is_file():
        raise CellwetError(f"--segmenter {folder}: not a model folder (expected {MODEL_FILE} and {MODEL_JSON} "
                           "written by cellwet train-segmenter)")
    try:
        meta = json.loads(f.read_text(encoding="utf-8"))
        for k in ("pixel_size_um", "work_pixel_size_um", "features", "median_cell_area_um2", "seed_fraction",
                  "min_area_fraction"):
            meta[k]
    except (ValueError, KeyError, TypeError) as exc:
        raise CellwetError(f"{f}: not a cellwet model description ({type(exc).__name__}: {exc})") from None
    return meta


@functools.lru_cache(maxsize=4)
def _load(folder: str, mtime: float):
    import joblib

    meta = read_model_json(folder)
    f = Path(folder) / MODEL_FILE
    try:
        forest = joblib.load(f)
    except Exception as exc:  # a damaged or foreign pickle raises whatever its bytes make it raise
        raise CellwetError(f"{f}: cannot load the trained segmenter ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:200]}); retrain it with cellwet train-segmenter") from None
    if not hasattr(forest, "predict_proba"):
        raise CellwetError(f"{f}: holds a {type(forest).__name__}, not a trained pixel classifier; "
                           "retrain it with cellwet train-segmenter")
    return forest, meta


def load_model(folder: str | Path) -> tuple:
    """(forest, meta) of a model folder, cached per folder (and its model file's time stamp)."""
    folder = Path(folder).resolve()
    read_model_json(folder)
    return _load(str(folder), (folder / MODEL_FILE).stat().st_mtime)


def versions() -> dict:
    from cellwet.analysis.provenance import library_versions

    return dict(cellwet=__version__, **library_versions())
