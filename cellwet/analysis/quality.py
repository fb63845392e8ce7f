"""Segmentation and tracking quality on the real sets and on a synthetic experiment.

``python3 -m cellwet.analysis.quality [--real DIR] [--synthetic EXPERIMENT] [--trained]`` prints the
numbers the docs quote: per-object F1 at IoU 0.5 and mean IoU on the real phase-contrast sets with
manual masks, the T98G tracks against Usiigaci's, and F1 / mean IoU of synthetic DIC (every 8th
frame) against the experiment's true masks (``truth/masks``). ``--trained``: only the trainable
segmenter, trained and evaluated on separate annotations of the real sets.

The real sets are not part of cellwet: each comes from its public source under its own licence, into a
folder the user chooses (docs/analysis.md, "The real sets", gives the commands). ``--real DIR`` names
that folder, else the environment variable ``CELLWET_REAL_DATA`` (which the tests read too); without
either the real sets are skipped.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.analysis.io import open_stack
from cellwet.analysis.pipeline import TrackSettings, track_file
from cellwet.analysis.segment import (DEFAULT_DIC_METHOD, DEFAULT_SHEAR_ANGLE_DEG, DIC_METHODS, match_instances,
                                      segment)
from cellwet.analysis.track_compare import compare_tracks

# the environment variable naming the folder of the real sets (the tests skip them without it)
REAL_DATA_ENV = "CELLWET_REAL_DATA"


def real_data_dir(path: str | Path | None = None) -> Path | None:
    """The folder of the real sets: ``path`` if given, else ``$CELLWET_REAL_DATA``, else None (no
    default: the sets are brought in by hand, docs/analysis.md "The real sets")."""
    import os

    if path is None:
        path = os.environ.get(REAL_DATA_ENV) or None
    return None if path is None else Path(path).expanduser()


def real_phase_quality(real: Path) -> list[dict]:
    """F1 / mean IoU of ``segment(modality="phase")`` on T98G train sets 1-3 and C2C12."""
    import tifffile
    from PIL import Image

    rows = []
    for s in ("set1", "set2", "set3"):
        base = real / "usiigaci-t98g-phase" / "train" / s
        r = match_instances(segment(tifffile.imread(base / "raw.tif"), modality="phase",
                                    pixel_size_um=0.87, cell_diameter_um=50),
                            np.array(Image.open(base / "instances_ids.png")))
        rows.append(dict(set=f"T98G {s}", f1=r["f1"], mean_iou=r["mean_iou"]))
    z = np.load(real / "laptrack-c2c12-phase" / "data_small.npz")
    rr = [match_instances(segment(z["images"][i], modality="phase", pixel_size_um=1.0,
                                  cell_diameter_um=15), z["labels"][i]) for i in range(10)]
    rows.append(dict(set="C2C12 (10 frames)", f1=float(np.mean([r["f1"] for r in rr])),
                     mean_iou=float(np.mean([r["mean_iou"] for r in rr]))))
    return rows


def trained_segmenter_quality(real: Path, *, seed: int = 0, **train_kw) -> list[dict]:
    """F1 at IoU 0.5 / mean IoU of the trainable segmenter (:mod:`cellwet.analysis.trainable`)
    on held-out annotations: trained on T98G sets 1 and 2, evaluated on set 3; trained on C2C12
    frames 0-4, evaluated on frames 5-9 (mean over the frames). Also the classical segmenter on
    the same evaluation frames, and the seconds each step took. ``train_kw`` go to
    :func:`cellwet.analysis.trainable.train` (e.g. ``smooth_px``)."""
    import time

    import tifffile
    from PIL import Image

    from cellwet.analysis import trainable

    rows = []
    base = real / "usiigaci-t98g-phase" / "train"
    imgs = [tifffile.imread(base / s / "raw.tif") for s in ("set1", "set2", "set3")]
    masks = [np.array(Image.open(base / s / "instances_ids.png")) for s in ("set1", "set2", "set3")]
    z = np.load(real / "laptrack-c2c12-phase" / "data_small.npz")
    cases = [("T98G set 3 (trained on sets 1, 2)", imgs[:2], masks[:2], imgs[2:], masks[2:], 0.87, 50.0),
             ("C2C12 frames 5-9 (trained on 0-4)", list(z["images"][:5]), list(z["labels"][:5]),
              list(z["images"][5:]), list(z["labels"][5:]), 1.0, 15.0)]
    for name, ti, tm, ei, em, px, d in cases:
        t0 = time.perf_counter()
        model = trainable.train(ti, tm, pixel_size_um=px, rng=np.random.default_rng(seed), **train_kw)
        t1 = time.perf_counter()
        rr = [match_instances(trainable.predict_labels(model, a, pixel_size_um=px), m) for a, m in zip(ei, em)]
        t2 = time.perf_counter()
        cc = [match_instances(segment(a, modality="phase", pixel_size_um=px, cell_diameter_um=d), m)
              for a, m in zip(ei, em)]
        rows.append(dict(set=name, f1=float(np.mean([r["f1"] for r in rr])),
                         mean_iou=float(np.mean([r["mean_iou"] for r in rr])),
                         f1_classical=float(np.mean([r["f1"] for r in cc])), train_s=t1 - t0,
                         predict_s_per_frame=(t2 - t1) / len(ei)))
    return rows


def training_annotations(real: Path) -> dict:
    """The training annotations of the fixed split only (never the evaluation frames): T98G sets 1
    and 2 (0.87 um/px), C2C12 frames 0-4 (1 um/px), as ``{name: (images, masks, pixel_size_um)}``."""
    import tifffile
    from PIL import Image

    base = real / "usiigaci-t98g-phase" / "train"
    z = np.load(real / "laptrack-c2c12-phase" / "data_small.npz")
    return {"T98G sets 1-2": ([tifffile.imread(base / s / "raw.tif") for s in ("set1", "set2")],
                              [np.array(Image.open(base / s / "instances_ids.png")) for s in ("set1", "set2")],
                              0.87),
            "C2C12 frames 0-4": (list(z["images"][:5]), list(z["labels"][:5]), 1.0)}


# The grids that chose the trainable segmenter's defaults (docs/analysis.md): training options
# (features, forest) x the watershed's options, every pair scored by cross_validate_trained.
CV_TRAIN_GRID = [dict(local_std=False), dict(local_std=True),
                 dict(local_std=True, n_estimators=150, max_depth=24),
                 dict(local_std=True, n_estimators=150, max_depth=32), dict(local_std=True, num_sigma=7),
                 dict(local_std=True, samples_per_class=40000)]
CV_POST_GRID = ([dict(markers="interior", seed_fraction=sf, smooth_px=sm, min_area_fraction=ma, fill_holes=fh)
                 for sf in (0.1, 0.2, 0.3) for sm in (0.0, 1.0, 1.5) for ma in (0.2, 0.3) for fh in (False, True)]
                + [dict(markers="distance", h_fraction=h, seed_fraction=sf, smooth_px=sm, min_area_fraction=0.2)
                   for h in (0.2, 0.3, 0.4) for sf in (0.1, 0.2) for sm in (0.0, 1.0)])
# The second round (docs/analysis.md, "The trainable segmenter on held-out annotations"): features
# (difference of Gaussians, ridge and structure-tensor texture, larger scales), a wider boundary class
# and augmented training copies, screened with 50-tree forests, against the watershed's seed threshold,
# seed size, smoothing and minimum object size; then the chosen features with the default forest.
CV2_TRAIN_GRID = [dict(n_estimators=50), dict(n_estimators=50, dog=True), dict(n_estimators=50, ridges=True),
                  dict(n_estimators=50, sigma_max_cells=0.7, num_sigma=6), dict(n_estimators=50, boundary_cells=0.08),
                  dict(n_estimators=50, augment=3), dict(n_estimators=50, ridges=True, dog=True),
                  dict(ridges=True), dict()]
CV2_POST_GRID = [dict(markers="interior", seed_threshold=t, seed_fraction=sf, smooth_px=sm, min_area_fraction=ma)
                 for t in (0.5, 0.6, 0.7, 0.8) for sf in (0.05, 0.1, 0.2) for sm in (1.0, 1.5, 2.0)
                 for ma in (0.1, 0.2, 0.3)]
CV_ROUNDS = {1: (CV_TRAIN_GRID, CV_POST_GRID), 2: (CV2_TRAIN_GRID, CV2_POST_GRID)}


def cross_validate_trained(annotations: dict, *, train_grid: list[dict], post_grid: list[dict],
                           seed: int = 0) -> pd.DataFrame:
    """Leave-one-image-out cross-validation of the trainable segmenter on ``annotations``
    (``{name: (images, masks, pixel_size_um)}``, at least two images each). On the real sets these
    are the training annotations of the fixed split, :func:`training_annotations` (T98G: train on
    set 1, score set 2 and the reverse; C2C12: train on four of frames 0-4, score the fifth): the
    procedure that chooses the defaults; the held-out evaluation frames (T98G set 3, C2C12 5-9) are
    never read. The criterion is the mean over the sets of the mean fold F1 (:func:`cv_summary`).

    Each dict of ``train_grid`` is passed to :func:`cellwet.analysis.trainable.train` (features,
    forest); for each fold's model every dict of ``post_grid`` overrides the watershed's options in
    the model's meta (``seed_fraction``, ``min_area_fraction``, ``smooth_px``, ``markers``,
    ``h_fraction``, ``fill_holes``) on the same class probabilities. Returns one row per (set,
    training config, post-processing config, fold) with the fold's F1 at IoU 0.5 and mean IoU."""
    from skimage.segmentation import relabel_sequential

    from cellwet.analysis import trainable

    rows = []
    for name, (imgs, masks, px) in annotations.items():
        for ti, tkw in enumerate(train_grid):
            for k in range(len(imgs)):
                keep = [i for i in range(len(imgs)) if i != k]
                forest, meta = trainable.train([imgs[i] for i in keep], [masks[i] for i in keep],
                                               pixel_size_um=px, rng=np.random.default_rng(seed), **tkw)
                p = trainable.probabilities(forest, meta, imgs[k], pixel_size_um=px)
                for pi, pkw in enumerate(post_grid):
                    lab = trainable.labels_from_probabilities(p, meta={**meta, **pkw})
                    lab = relabel_sequential(trainable.resize_labels(lab, imgs[k].shape))[0]
                    r = match_instances(lab, masks[k])
                    rows.append(dict(set=name, train=ti, post=pi, fold=k, f1=r["f1"], mean_iou=r["mean_iou"],
                                     train_config=repr(tkw), post_config=repr(pkw)))
    return pd.DataFrame(rows)


def cv_summary(cv: pd.DataFrame) -> pd.DataFrame:
    """Mean fold F1 per set and configuration, and their mean over the two sets (the criterion),
    best first."""
    t = cv.groupby(["train_config", "post_config", "set"])["f1"].mean().unstack("set")
    t["mean"] = t.mean(axis=1)
    return t.sort_values("mean", ascending=False)


def t98g_track_agreement(real: Path) -> dict:
    """Our T98G tracks against Usiigaci's automated ones (30 px pairing)."""
    base = real / "usiigaci-t98g-phase"
    ours, _ = track_file(base / "T98G_sample", pixel_size_um=0.87, frame_interval_s=612.0,
                         settings=TrackSettings(modality="phase", cell_diameter_um=50.0, max_step_um=40.0))
    ref = pd.read_csv(base / "T98G_sample_Exp_2018-08-31T161026" / "tracks.csv")
    ref = ref.assign(frame=ref["frame"].round().astype(int), x=ref["x"] / 0.87, y=ref["y"] / 0.87)
    return compare_tracks(ours, ref, max_distance_px=30)


def synthetic_dic_quality(experiment: Path, *, every: int = 8, dic_method: str = DEFAULT_DIC_METHOD,
                          shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG, pattern: str = "*_dic.ome.tif",
                          predict=None) -> dict:
    """Mean F1 / mean IoU (per object at IoU 0.5, :func:`cellwet.analysis.segment.match_instances`)
    against ``truth/masks`` over every ``every``-th frame of every DIC stack matching ``pattern``:
    of ``predict(frame, pixel_size_um) -> labels`` (e.g. a trained segmenter), by default
    ``segment(modality="dic")`` with ``dic_method`` and ``shear_angle_deg``."""
    import tifffile

    if predict is None:
        def predict(frame, px):
            return segment(frame, modality="dic", pixel_size_um=px, cell_diameter_um=10.0, dic_method=dic_method,
                           shear_angle_deg=shear_angle_deg)
    f1, iou = [], []
    for f in sorted((experiment / "images").glob(pattern)):
        st = open_stack(f, require_time=True)
        truth = tifffile.imread(experiment / "truth" / "masks" / f.name.replace("_dic.", "_dic_labels."))
        for t in range(0, st.n_frames, every):
            r = match_instances(predict(st.frame(t), st.pixel_size_um), truth[t])
            f1.append(r["f1"])
            iou.append(r["mean_iou"])
    return dict(frames=len(f1), f1=float(np.mean(f1)), mean_iou=float(np.mean(iou)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m cellwet.analysis.quality", description=__doc__)
    ap.add_argument("--real", type=Path, default=None, metavar="DIR",
                    help="the folder holding usiigaci-t98g-phase/ and laptrack-c2c12-phase/ (docs/analysis.md, "
                    f"'The real sets'; default: ${REAL_DATA_ENV}, else the real sets are skipped)")
    ap.add_argument("--synthetic", type=Path, help="a cellwet synth output folder")
    ap.add_argument("--dic-method", choices=DIC_METHODS, default=DEFAULT_DIC_METHOD,
                    help="--synthetic: the DIC segmentation to score (default %(default)s)")
    ap.add_argument("--shear-angle-deg", type=float, default=DEFAULT_SHEAR_ANGLE_DEG,
                    help="--synthetic, --dic-method reconstruct: the shear direction (default %(default)s)")
    ap.add_argument("--trained", action="store_true", help="only the trainable segmenter on held-out "
                    "annotations of the real sets (a few minutes)")
    ap.add_argument("--smooth-px", type=float, default=None,
                    help="--trained: the model's probability smoothing (default: the trainer's, 1.5 px)")
    ap.add_argument("--cv", type=Path, metavar="CSV", help="only the cross-validation inside the training "
                    "annotations that chose the trainable segmenter's defaults (the grids of --cv-round; "
                    "round 1 about 30 min on 2 cores, round 2 about 35 min); the folds to CSV, the best "
                    "configurations printed")
    ap.add_argument("--cv-round", type=int, choices=sorted(CV_ROUNDS), default=max(CV_ROUNDS),
                    help="--cv: which grids (1: CV_TRAIN_GRID x CV_POST_GRID; 2: CV2_TRAIN_GRID x CV2_POST_GRID; "
                    "default %(default)s)")
    ap.add_argument("--cv-train", type=int, nargs="+", metavar="I",
                    help="--cv: only these entries of the round's training grid (0-based)")
    args = ap.parse_args(argv)
    args.real = real_data_dir(args.real)
    if (args.cv is not None or args.trained) and (args.real is None or not args.real.is_dir()):
        ap.error(f"--cv and --trained need the real sets: give --real DIR or set {REAL_DATA_ENV} "
                 f"(got {args.real}; docs/analysis.md, 'The real sets', says how to bring them in)")
    if args.cv is not None:
        from cellwet.outputs import write_csv

        train_grid, post_grid = CV_ROUNDS[args.cv_round]
        if args.cv_train:
            train_grid = [train_grid[i] for i in args.cv_train]
        cv = cross_validate_trained(training_annotations(args.real), train_grid=train_grid, post_grid=post_grid)
        write_csv(args.cv, cv)
        with pd.option_context("display.width", 250, "display.max_colwidth", 200):
            print(cv_summary(cv).head(10).round(3).to_string())
        return 0
    if args.trained:
        kw = {} if args.smooth_px is None else dict(smooth_px=args.smooth_px)
        for r in trained_segmenter_quality(args.real, **kw):
            print(f"{r['set']}: trained F1 {r['f1']:.3f}, mean IoU {r['mean_iou']:.3f} (classical F1 "
                  f"{r['f1_classical']:.3f}); training {r['train_s']:.0f} s, {r['predict_s_per_frame']:.2f} "
                  "s per frame")
        return 0
    if args.real is not None and args.real.exists():
        for r in real_phase_quality(args.real):
            print(f"{r['set']}: F1 {r['f1']:.3f}, mean IoU {r['mean_iou']:.3f}")
        t = t98g_track_agreement(args.real)
        print(f"T98G tracks vs Usiigaci: recall {t['recall']:.3f}, precision {t['precision']:.3f}, "
              f"links {t['link_agreement']:.3f} of {t['reference_links_compared']}")
    else:
        print(f"{args.real or '--real DIR / $' + REAL_DATA_ENV}: not found; real sets skipped")
    if args.synthetic is not None:
        s = synthetic_dic_quality(args.synthetic, dic_method=args.dic_method, shear_angle_deg=args.shear_angle_deg)
        print(f"synthetic DIC ({s['frames']} frames, {args.dic_method}): F1 {s['f1']:.3f}, mean IoU "
              f"{s['mean_iou']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
