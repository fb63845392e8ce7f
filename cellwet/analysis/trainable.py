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
another label), and a random forest learns the class from the features on a random sample of
pixels: a total budget (``samples``, :data:`DEFAULT_SAMPLES`; ``train-segmenter --samples``) split
evenly across the three classes and, within a class, across the frames (a class a frame holds fewer
pixels of gives all it has; a frame whose share is zero is not featurised), so the fitting time is
bounded whatever the number of annotated frames. The forest's fitting time grows with the sample,
not the frames: two 41-frame stacks train about as fast as two frames (``cellwet bench --suite
train``). ``jobs`` featurise frames and grow trees in parallel threads; the model does not depend on
``jobs`` (each frame draws from its own generator spawned from ``rng``).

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
import logging
import math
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
# the total number of training pixels (all frames, all classes) when none is given: the forest's
# fitting time grows with it (about 30 s per 100,000 on one core, 150 trees), not with the frames
DEFAULT_SAMPLES = 100_000
# trees grown between two updates of the progress bar
TREE_CHUNK = 10
_log = logging.getLogger(__name__)

def sample_plan(n_frames: int, samples: int, n_classes: int = 3) -> np.ndarray:
    """How many pixels of each class (columns) each frame (rows) gives to a total budget of
    ``samples``: the budget split evenly across the classes, each class's share across the frames,
    the remainders on frames spread evenly over the sequence. The sum is ``samples`` exactly."""
    plan = np.zeros((n_frames, n_classes), np.int64)
    for c in range(n_classes):
        budget = samples // n_classes + (1 if c < samples % n_classes else 0)
        base, extra = divmod(budget, n_frames)
        plan[:, c] = base
        if extra:
            plan[(np.arange(extra) * n_frames) // extra, c] += 1
    return plan


def pixel_size_of(images: list, given: float | None) -> float:
    """The pixel size (um) to train at: ``given`` (``--pixel-size-um``; each file's metadata is
    checked against it when read, a disagreement refused), else the images' metadata, which every
    image must carry and agree on within 1%; refused in one line otherwise (as ``track`` does)."""
    if given is not None:
        return float(given)
    from cellwet.analysis.io import open_stack

    found = []
    for ip in images:
        p = Path(ip)
        if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"):
            raise CellwetError(f"{p}: no pixel size in the file metadata (a {p.suffix.lstrip('.').upper()} "
                               "carries none); pass --pixel-size-um")
        with open_stack(p, require_pixel=True, sequence_axis="T") as st:
            found.append((p, float(st.pixel_size_um), st.pixel_size_source))
    p0, v0, s0 = found[0]
    for p, v, src in found[1:]:
        if abs(v - v0) > 0.01 * v0:
            raise CellwetError(f"{p}: pixel size {v:g} um in the file metadata ({src}) but {v0:g} um in {p0} "
                               f"({s0}); a segmenter trains at one pixel size: train on images of one pixel "
                               "size, or pass --pixel-size-um to override both")
    return v0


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
          boundary_um: float | None = None, cell_px: float | None = 32.0, samples: int | None = None,
          samples_per_class: int | None = None, jobs: int | None = None, n_estimators: int = 150,
          max_depth: int = 24, seed_fraction: float = 0.1,
          min_area_fraction: float = 0.2, smooth_px: float = 1.5, local_std: bool = True,
          markers: str = "interior", h_fraction: float = 0.3, fill_holes: bool = False,
          seed_threshold: float = 0.6, sigma_max_cells: float = 1 / 3, boundary_cells: float = 1 / 25,
          dog: bool = False, ridges: bool = False, augment: int = 1, sources: list | None = None):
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
    left at values that add nothing. ``samples``: the total pixel budget (default
    :data:`DEFAULT_SAMPLES`, split by :func:`sample_plan`); ``samples_per_class`` instead caps each
    class of each frame (the sampling before the budget: its cost grows with the frames); ``jobs``
    threads (default 1) for the features and the forest (``train-segmenter --samples/--jobs``, through
    :func:`cellwet.analysis.pipeline.train_segmenter`). ``sources`` (one name per mask, e.g. its file) are named in
    the refusals: masks with negative ids, without objects, or without one of the three classes
    (a forest that never saw a class cannot segment). Returns
    ``(forest, meta)``; ``meta`` is what model.json records besides files and versions."""
    from sklearn.ensemble import RandomForestClassifier

    if len(images) != len(masks) or not images:
        raise CellwetError(f"train-segmenter: {len(images)} image(s) and {len(masks)} mask(s); expected "
                           "one mask per image, at least one")
    from cellwet.analysis.io import check_label_dtype, check_label_ids

    names = [str(x) for x in sources] if sources is not None else [f"mask {i}" for i in range(len(masks))]
    if len(names) != len(masks):
        raise CellwetError(f"train-segmenter: {len(names)} source name(s) for {len(masks)} mask(s)")
    everyone = ", ".join(dict.fromkeys(names))
    areas = []
    for m, name in zip(masks, names):
        m = np.asarray(m)
        check_label_dtype(m.dtype, name)
        check_label_ids(m, name)
        counts = np.bincount(m.ravel().astype(np.int64))[1:]
        areas += list(counts[counts > 0])
    if not areas:
        raise CellwetError(f"{everyone}: the masks hold no objects (expected labelled cells, 0 = background)")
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
    jobs = int(jobs if jobs is not None else 1)
    if samples_per_class is not None:  # a cap per class and frame (the cost grows with the frames)
        plan = np.full((len(images), len(CLASSES)), int(samples_per_class), np.int64)
        budget = None
    else:
        budget = int(samples if samples is not None else DEFAULT_SAMPLES)
        if budget < len(CLASSES):
            raise CellwetError(f"--samples {budget}: expected at least {len(CLASSES)} (one pixel per class)")
        plan = sample_plan(len(images), budget)
    # one generator per frame, spawned in order: the sample does not depend on jobs
    frame_rngs = [np.random.default_rng(s) for s in rng.integers(2 ** 63, size=len(images))]
    used = [i for i in range(len(images)) if plan[i].any()]

    def frame_sample(i):
        r = frame_rngs[i]
        a = to_work_scale(images[i], pixel_size_um=pixel_size_um, meta=meta0, what="training image")
        # with augment > 1 the frame's share is split among its copies (the same training size)
        quota = np.ceil(plan[i] / copies).astype(np.int64)
        xs, ys = [], []
        for a, lab in augmented(a, resize_labels(masks[i], a.shape), r, copies):
            cls = pixel_classes(lab, boundary_px=bpx).ravel()
            picks = []
            for c in range(len(CLASSES)):
                idx = np.flatnonzero(cls == c)
                if idx.size > quota[c]:
                    idx = np.sort(r.choice(idx, int(quota[c]), replace=False))
                picks.append(idx)
            f = features(a, pixel_size_um=work, feature_params=fp)
            f = f.reshape(-1, f.shape[-1])
            for c, idx in enumerate(picks):
                xs.append(f[idx])
                ys.append(np.full(idx.size, c, np.uint8))
        return xs, ys

    from cellwet.progress import progress

    X, y = [], []
    if jobs > 1 and len(used) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(jobs, len(used))) as pool:
            results = progress(pool.map(frame_sample, used), total=len(used), desc="train-segmenter: features")
            for xs, ys in results:
                X += xs
                y += ys
    else:
        for i in progress(used, total=len(used), desc="train-segmenter: features"):
            xs, ys = frame_sample(i)
            X += xs
            y += ys
    X, y = np.concatenate(X), np.concatenate(y)
    missing = [f"{CLASSES[c]} ({what})" for c, what in enumerate(
        ("0, around the cells", "cell pixels away from their edges", "the cells' edge pixels")) if not (y == c).any()]
    if missing:
        raise CellwetError(f"{everyone}: the masks hold no {' and no '.join(missing)} pixels at the working pixel "
                           f"size {work:g} um; a forest that never saw a class cannot segment: expected cells "
                           "(ids > 0) of several pixels on a background (0)")
    # grown TREE_CHUNK trees at a time (warm start: the same trees as one fit) for the progress bar
    from sklearn.utils.class_weight import compute_class_weight

    # "balanced" weights of the whole sample, given explicitly (the preset warns with warm_start)
    present = np.unique(y)
    weights = dict(zip(present.tolist(), compute_class_weight("balanced", classes=present, y=y).tolist()))
    forest = RandomForestClassifier(n_estimators=min(TREE_CHUNK, n_estimators), max_depth=max_depth,
                                    n_jobs=jobs, class_weight=weights, warm_start=True,
                                    random_state=int(rng.integers(2 ** 31)))
    _log.info("train-segmenter: fitting %d trees on %d pixels (%d features) on %d thread(s)", n_estimators,
              len(y), X.shape[1], jobs)
    steps = list(range(min(TREE_CHUNK, n_estimators), n_estimators, TREE_CHUNK)) + [n_estimators]
    for n_trees in progress(steps, total=len(steps), desc="train-segmenter: trees"):
        forest.set_params(n_estimators=n_trees)
        forest.fit(X, y)
    forest.set_params(warm_start=False, n_jobs=1)
    meta = dict(classes=list(CLASSES), **meta0, features=dict(
        function="skimage.feature.multiscale_basic_features", intensity=True, edges=True, texture=True,
        normalisation="1st-99th percentile to 0-1", **fp), boundary_px=bpx,
        median_cell_area_um2=median_area_um2, seed_fraction=seed_fraction,
        min_area_fraction=min_area_fraction, smooth_px=float(smooth_px), markers=markers,
        h_fraction=float(h_fraction), fill_holes=bool(fill_holes), seed_threshold=float(seed_threshold),
        augment=copies, **({} if budget is None else dict(samples=budget)),
        n_training_frames=len(used), n_training_pixels=int(len(y)),
        forest=dict(n_estimators=n_estimators, max_depth=max_depth))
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


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


_POSITIVE = (lambda v: _num(v) and v > 0, "a positive number")
_FRACTION = (lambda v: _num(v) and 0 <= v <= 1, "a number from 0 to 1")
_BOOL = (lambda v: isinstance(v, bool), "true or false")
_TRUE = (lambda v: v is True, "true (the only features cellwet computes)")
_COUNT = (lambda v: _int(v) and v >= 1, "an integer >= 1")
_TEXT = (lambda v: isinstance(v, str), "a string")
# model.json: key -> (check, what it expects, required); nested tables are dicts of the same
FEATURE_KEYS = {
    "function": (lambda v: v == "skimage.feature.multiscale_basic_features",
                 '"skimage.feature.multiscale_basic_features"', False),
    "intensity": _TRUE + (False,), "edges": _TRUE + (False,), "texture": _TRUE + (False,),
    "normalisation": (lambda v: v == "1st-99th percentile to 0-1", '"1st-99th percentile to 0-1"', False),
    "sigma_min_um": _POSITIVE + (True,), "sigma_max_um": _POSITIVE + (True,),
    "num_sigma": _COUNT + (True,),
    "local_std": _BOOL + (False,), "dog": _BOOL + (False,), "ridges": _BOOL + (False,),
}
FOREST_KEYS = {"n_estimators": _COUNT + (False,),
               "max_depth": (lambda v: v is None or (_int(v) and v >= 1), "an integer >= 1 or null", False)}
TRAINING_KEYS = {k: _TEXT + (False,) for k in ("image", "image_sha256", "masks", "masks_sha256")}
MODEL_KEYS = {
    "classes": (lambda v: v == list(CLASSES), json.dumps(list(CLASSES)), False),
    "pixel_size_um": _POSITIVE + (True,), "work_pixel_size_um": _POSITIVE + (True,),
    "features": (FEATURE_KEYS, "a table of the feature settings", True),
    "boundary_px": _COUNT + (False,),
    "median_cell_area_um2": _POSITIVE + (True,),
    "seed_fraction": _FRACTION + (True,), "min_area_fraction": _FRACTION + (True,),
    "smooth_px": (lambda v: _num(v) and v >= 0, "a number >= 0", False),
    "markers": (lambda v: v in MARKERS, " or ".join(f'"{m}"' for m in MARKERS), False),
    "h_fraction": (lambda v: _num(v) and 0 < v <= 1, "a number above 0, at most 1", False),
    "fill_holes": _BOOL + (False,),
    "seed_threshold": (lambda v: _num(v) and 0 < v < 1, "a number between 0 and 1 (both excluded)", False),
    "augment": _COUNT + (False,),
    "n_training_pixels": _COUNT + (False,), "samples": _COUNT + (False,), "n_training_frames": _COUNT + (False,),
    "forest": (FOREST_KEYS, "a table (n_estimators, max_depth)", False),
    "seed": (lambda v: _int(v) and v >= 0, "an integer >= 0", False),
    "training": ("list", "a list of tables (image, image_sha256, masks, masks_sha256)", False),
    "versions": (lambda v: isinstance(v, dict) and all(isinstance(x, (str, type(None))) for x in v.values()),
                 "a table of library versions (strings)", False),
}


def _shown(v) -> str:
    text = json.dumps(v) if not isinstance(v, float) or math.isfinite(v) else repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_table(f: Path, table, spec: dict, prefix: str) -> None:
    """Refuse an unknown, missing or wrong key of one table of model.json, naming the file and key."""
    for k in table:
        if k not in spec:
            raise CellwetError(f"{f}: unknown key {prefix}{k}; expected one of {', '.join(spec)} "
                               "(a model folder written by cellwet train-segmenter)")
    for k, (check, expected, required) in spec.items():
        name = f"{prefix}{k}"
        if k not in table:
            if required:
                raise CellwetError(f"{f}: key {name} is missing; expected {expected}")
            continue
        v = table[k]
        if isinstance(check, dict):
            if not isinstance(v, dict):
                raise CellwetError(f"{f}: key {name}: expected {expected}, got {_shown(v)}")
            _check_table(f, v, check, f"{name}.")
        elif check == "list":
            if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
                raise CellwetError(f"{f}: key {name}: expected {expected}, got {_shown(v)}")
            for i, x in enumerate(v):
                _check_table(f, x, TRAINING_KEYS, f"{name}[{i}].")
        elif not check(v):
            raise CellwetError(f"{f}: key {name}: expected {expected}, got {_shown(v)}")


def check_model_meta(meta, *, where: str | Path) -> dict:
    """Refuse a model description (model.json's content) as strictly as an analysis config: every
    key known, each of its type and range, the ones prediction needs present; ``where`` (the file)
    is named with the key. Returns ``meta``."""
    f = Path(where)
    if not isinstance(meta, dict):
        raise CellwetError(f"{f}: expected a table of the model's settings (a model folder written by "
                           f"cellwet train-segmenter), got {_shown(meta)}")
    _check_table(f, meta, MODEL_KEYS, "")
    fp = meta["features"]
    if fp["sigma_max_um"] < fp["sigma_min_um"]:
        raise CellwetError(f"{f}: key features.sigma_max_um: expected at least features.sigma_min_um "
                           f"({fp['sigma_min_um']:g}), got {_shown(fp['sigma_max_um'])}")
    if meta["work_pixel_size_um"] < meta["pixel_size_um"] * (1 - 1e-9):
        raise CellwetError(f"{f}: key work_pixel_size_um: expected at least pixel_size_um "
                           f"({meta['pixel_size_um']:g}: the classifier works at the training pixel size or "
                           f"a coarser one), got {_shown(meta['work_pixel_size_um'])}")
    return meta


def n_features(feature_params: dict) -> int:
    """How many features per pixel :func:`features` computes with these settings (what the forest
    must have been trained on)."""
    n = int(feature_params["num_sigma"])
    count = 4 * n  # multiscale_basic_features: intensity, gradient magnitude, two Hessian eigenvalues
    if feature_params.get("local_std", False):
        count += n
    if feature_params.get("dog", False):
        count += n - 1
    if feature_params.get("ridges", False):
        count += 4 * max(1, (n + 1) // 2)  # bright and dark sato ridges, two structure-tensor eigenvalues
    return count


def read_model_json(folder: str | Path) -> dict:
    """The checked model.json of a model folder (:func:`check_model_meta`); refused in one line
    naming the file (and the key) otherwise."""
    folder = Path(folder)
    f = folder / MODEL_JSON
    if not folder.is_dir() or not f.is_file() or not (folder / MODEL_FILE).is_file():
        raise CellwetError(f"--segmenter {folder}: not a model folder (expected {MODEL_FILE} and {MODEL_JSON} "
                           "written by cellwet train-segmenter)")
    try:
        meta = json.loads(f.read_text(encoding="utf-8"), parse_constant=lambda c: float(c))
    except (ValueError, UnicodeDecodeError) as exc:
        raise CellwetError(f"{f}: not a cellwet model description ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:160]})") from None
    return check_model_meta(meta, where=f)


def check_forest(forest, meta: dict, *, where: str | Path) -> None:
    """Refuse a forest that does not belong to its model.json: other classes than background,
    interior and boundary, or another feature count than the feature settings give."""
    folder = Path(where)
    f = folder / MODEL_FILE
    classes = getattr(forest, "classes_", None)
    n_in = getattr(forest, "n_features_in_", None)
    if classes is None or n_in is None:
        raise CellwetError(f"{f}: holds an untrained {type(forest).__name__}; retrain it with "
                           "cellwet train-segmenter")
    if [int(c) for c in np.asarray(classes).ravel()] != list(range(len(CLASSES))):
        raise CellwetError(f"{f}: the forest knows the classes {[int(c) for c in np.asarray(classes).ravel()]}, "
                           f"expected {list(range(len(CLASSES)))} ({', '.join(CLASSES)}): it was trained on "
                           "masks without all three; retrain it with cellwet train-segmenter")
    want = n_features(meta["features"])
    if int(n_in) != want:
        raise CellwetError(f"{folder / MODEL_JSON}: key features: its settings give {want} features per "
                           f"pixel, the forest in {MODEL_FILE} was trained on {int(n_in)}: the two files do "
                           "not belong together; retrain it with cellwet train-segmenter")


@functools.lru_cache(maxsize=4)
def _load(folder: str, stamp: tuple):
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
    check_forest(forest, meta, where=folder)
    return forest, meta


def load_model(folder: str | Path) -> tuple:
    """(forest, meta) of a model folder, both checked (:func:`read_model_json`,
    :func:`check_forest`), cached per folder and the time stamps and sizes of its two files."""
    folder = Path(folder).resolve()
    try:
        stamp = tuple((s.st_mtime_ns, s.st_size) for s in ((folder / n).stat() for n in (MODEL_FILE, MODEL_JSON)))
    except OSError:
        read_model_json(folder)  # the one-line refusal of a folder that is not a model folder
        raise
    # checked once per version of the files (on a cache miss, in _load), not for every frame
    return _load(str(folder), stamp)


def versions() -> dict:
    from cellwet.analysis.provenance import library_versions

    return dict(cellwet=__version__, **library_versions())
