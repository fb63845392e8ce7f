"""Benchmarks of the analysis (not timed tests): segmentation and linking throughput on a
121-frame 512 x 512 DIC stack with about 20 cells, and the peak memory of tracking a large stack
read lazily (measured in a child process, so the figure is that run's own peak RSS)."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.analysis import tracking
from cellwet.analysis.io import open_stack
from cellwet.analysis.segment import segment
from cellwet.outputs import (atomic_write_text, markdown_table, prepare_out_dir, provenance, releases_out_dirs,
                             write_json)
from cellwet.synth.experiment import render_dic, thickness_map


def _dic_frames(*, n_frames: int, size: int, n_cells: int, pixel_size_um: float, rng, with_labels: bool = False):
    """Frames of ``size``^2 with ``n_cells`` cells drifting up +x at 0.15 um/s (with their true
    labels: ``(frame, labels)`` pairs)."""
    pos = rng.uniform(20, size * pixel_size_um - 20, (n_cells, 2))
    vel = rng.normal(0, 0.1, (n_cells, 2)) + [0.15, 0]
    angles = rng.uniform(0, np.pi, n_cells)
    elong = rng.uniform(1.1, 1.4, n_cells)
    bg = np.ones((size, size))
    for t in range(n_frames):
        p = pos + t * 15.0 * vel
        cells = pd.DataFrame({"x_um": p[:, 0], "y_um": p[:, 1]})
        opl, lab = thickness_map((size, size), cells, pixel_size_um=pixel_size_um, origin_um=(0, 0),
                                 diameter_um=10.0, angles=angles, elong=elong)
        img = render_dic(opl, rng=rng, pixel_size_um=pixel_size_um, background=bg)
        yield (img, lab) if with_labels else img


def make_dic_stack(path: Path, *, n_frames: int = 121, size: int = 512, n_cells: int = 20,
                   pixel_size_um: float = 0.8, seed: int = 0, tile: int = 512) -> None:
    """A synthetic DIC stack written frame by frame (never whole in memory). A frame larger than
    ``tile`` is a mosaic of independently rendered tiles (rendering cost grows with cells x
    pixels, so a 2048^2 frame with 320 cells is rendered as 16 tiles of 512^2 with 20 each)."""
    import tifffile

    rng = np.random.default_rng(seed)
    meta = {"axes": "TYX", "PhysicalSizeX": pixel_size_um, "PhysicalSizeY": pixel_size_um,
            "TimeIncrement": 15.0}
    k = max(1, size // tile) if size % tile == 0 else 1
    ts = size // k
    gens = [_dic_frames(n_frames=n_frames, size=ts, n_cells=max(1, n_cells // (k * k)),
                        pixel_size_um=pixel_size_um, rng=np.random.default_rng(rng.integers(2**32)))
            for _ in range(k * k)]

    def frames():
        for _ in range(n_frames):
            tiles = [next(g) for g in gens]
            yield np.block([[tiles[i * k + j] for j in range(k)] for i in range(k)])

    tifffile.imwrite(path, data=frames(), shape=(n_frames, size, size), dtype=np.uint16, ome=True,
                     bigtiff=True, metadata=meta, photometric="minisblack")


def throughput(path: Path) -> dict:
    st = open_stack(path, frame_interval_s=15.0)
    t0 = time.perf_counter()
    dets = [tracking.detect(segment(st.frame(t), modality="dic", pixel_size_um=st.pixel_size_um,
                                    cell_diameter_um=10.0), t) for t in range(st.n_frames)]
    t_seg = time.perf_counter() - t0
    det = pd.concat(dets, ignore_index=True)
    t0 = time.perf_counter()
    tracks = tracking.link(det, search_range_px=8.0 / st.pixel_size_um, memory=2)
    t_link = time.perf_counter() - t0
    return dict(frames=st.n_frames, frame_shape=list(st.frame_shape), detections=len(det),
                tracks=int(tracks["particle"].nunique()), segmentation_s=t_seg, linking_s=t_link,
                segmentation_fps=st.n_frames / t_seg, linking_fps=st.n_frames / t_link,
                total_s=t_seg + t_link)


def segmenter_throughput(path: Path, *, n_frames: int | None = None, seed: int = 1,
                         n_estimators: int | None = None) -> list[dict]:
    """Frames per second of each segmenter on the stack at ``path`` (its first ``n_frames``): the
    classical ``dic`` segmentation by each method (reconstruct, the default, and texture), and the
    trainable one (:mod:`cellwet.analysis.trainable`)
    trained on two other rendered frames of the same kind with their true labels (its training
    time reported apart)."""
    from cellwet.analysis import trainable

    st = open_stack(path, frame_interval_s=15.0)
    n = st.n_frames if n_frames is None else min(n_frames, st.n_frames)
    px = st.pixel_size_um
    rng = np.random.default_rng(seed)
    pairs = list(_dic_frames(n_frames=2, size=st.frame_shape[0], n_cells=20, pixel_size_um=px, rng=rng,
                             with_labels=True))
    t0 = time.perf_counter()
    forest = {} if n_estimators is None else {"n_estimators": n_estimators}  # tests: a small forest
    model = trainable.train([p[0] for p in pairs], [p[1] for p in pairs], pixel_size_um=px, rng=rng, **forest)
    t_train = time.perf_counter() - t0
    rows = []
    for name, fn in (("classical (dic, reconstruct: the default)",
                      lambda a: segment(a, modality="dic", pixel_size_um=px, cell_diameter_um=10.0)),
                     ("classical (dic, texture)",
                      lambda a: segment(a, modality="dic", pixel_size_um=px, cell_diameter_um=10.0,
                                        dic_method="texture")),
                     ("trained (random forest)", lambda a: trainable.predict_labels(model, a, pixel_size_um=px))):
        t0 = time.perf_counter()
        n_obj = sum(int(fn(st.frame(t)).max()) for t in range(n))
        dt = time.perf_counter() - t0
        rows.append(dict(segmenter=name, frames=n, frame_shape="x".join(map(str, st.frame_shape)),
                         objects_per_frame=n_obj / n, seconds=dt, fps=n / dt,
                         training_s=t_train if name.startswith("trained") else None))
    return rows


def _child_peak(path: str) -> None:
    r = throughput(Path(path))
    r["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(r))


def peak_memory(path: Path) -> dict:
    out = subprocess.run([sys.executable, "-c",
                          f"from cellwet.bench.analysis import _child_peak; _child_peak({str(path)!r})"],
                         capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["file_mb"] = path.stat().st_size / 2 ** 20
    return r


@releases_out_dirs
def run_analysis_bench(out, *, quick: bool = False, large: bool = False, force: bool = False) -> dict:
    """``cellwet bench --suite analysis``: throughput on 121 x 512^2 (quick: 31 frames), and with
    ``large`` the peak memory of tracking a 121 x 2048^2 uint16 stack (1 GB) read lazily."""
    import trackpy  # noqa: F401 (imported before timing: its import is not linking time)

    outp = prepare_out_dir(out, force=force)
    res = {}
    p = outp / "stack512.ome.tif"
    make_dic_stack(p, n_frames=31 if quick else 121)
    res["stack_512"] = peak_memory(p)
    seg_rows = segmenter_throughput(p)
    p.unlink()
    if large:
        p = outp / "stack2048.ome.tif"
        make_dic_stack(p, n_frames=121, size=2048, n_cells=320)
        res["stack_2048"] = peak_memory(p)
        p.unlink()
    import pandas as pd

    table = markdown_table(pd.DataFrame([{"stack": k, **r} for k, r in res.items()]), {
        "stack": "{stack}", "frames": "{frames}", "detections": "{detections}",
        "segmentation fps": "{segmentation_fps:.1f}", "linking fps": "{linking_fps:.1f}",
        "total s": "{total_s:.1f}", "peak RSS MB": "{peak_rss_mb:.0f}", "file MB": "{file_mb:.0f}"})
    seg_table = markdown_table(pd.DataFrame(seg_rows), {
        "segmenter": "{segmenter}", "frames": "{frames}", "frame": "{frame_shape}",
        "objects per frame": "{objects_per_frame:.1f}", "frames/s": "{fps:.2f}", "s": "{seconds:.1f}"})
    t_train = next(r["training_s"] for r in seg_rows if r["training_s"] is not None)
    table += (f"\n\nSegmentation per segmenter (one process; the trained model's training on two "
              f"frames took {t_train:.1f} s):\n\n{seg_table}")
    atomic_write_text(outp / "bench_analysis.md", table + "\n")
    write_json(outp / "bench_analysis.json", provenance(command="bench analysis", results=res,
                                                        segmenters=seg_rows))
    return {"table": table}


# the train suite: which day's stacks train the segmenter, which one is held out to score it
TRAIN_DAY, HELD_OUT_DAY = 1, 3
TRAIN_STACKS = ("h7_PDMS", "h7_PEG")


def _dic_pair(experiment: Path, day: int, condition: str) -> tuple[Path, Path]:
    name = f"day{day}_L360_{condition}_dic"
    return (experiment / "images" / f"{name}.ome.tif",
            experiment / "truth" / "masks" / f"{name}_labels.ome.tif")


def _first_frames(src: Path, dst: Path, n: int) -> None:
    """The first ``n`` frames of an OME-TIFF stack, with its pixel size and frame interval."""
    import tifffile

    from cellwet.analysis.io import write_ome_tiff

    st = open_stack(src, require_pixel=False, frame_interval_s=None)
    with tifffile.TiffFile(src) as tf:
        data = tf.series[0].asarray()[:n]
    write_ome_tiff(dst, data, axes="TYX", pixel_size_um=st.pixel_size_um, frame_interval_s=st.frame_interval_s)


def held_out_f1(experiment: Path, model_dir: Path | None, *, day: int = HELD_OUT_DAY, every: int = 8) -> dict:
    """Per-object F1 at IoU 0.5 and mean IoU (:func:`cellwet.analysis.quality.synthetic_dic_quality`)
    over every ``every``-th frame of each DIC stack of ``day`` against its true masks: the trained
    model at ``model_dir``, or the classical DIC segmenter (default method) when it is None."""
    from cellwet.analysis import trainable
    from cellwet.analysis.quality import synthetic_dic_quality

    predict = None
    if model_dir is not None:
        model = trainable.load_model(model_dir)

        def predict(frame, px):
            return trainable.predict_labels(model, frame, pixel_size_um=px)
    return synthetic_dic_quality(experiment, every=every, pattern=f"day{day}_*_dic.ome.tif", predict=predict)


def train_run(images: list, masks: list, out: Path, *, jobs: int, samples: int | None = None) -> dict:
    """``cellwet train-segmenter`` in a child process (its wall time and peak RSS: the figures a
    user sees), reading the pixel size from the files."""
    cmd = [sys.executable, "-c", "import sys; from cellwet.cli import main; sys.exit(main(sys.argv[1:]))",
           "-q", "train-segmenter", "--images", *map(str, images),
           "--masks", *map(str, masks), "--jobs", str(jobs), "--out", str(out)]
    if samples is not None:
        cmd += ["--samples", str(samples)]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"train-segmenter failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    meta = json.loads((out / "model.json").read_text())
    return dict(wall_s=wall, peak_rss_mb=resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
                n_training_pixels=meta["n_training_pixels"], n_training_frames=meta["n_training_frames"],
                samples=meta.get("samples"), output=done.stdout.strip())


@releases_out_dirs
def run_train_bench(out, *, quick: bool = False, jobs: int | None = None, force: bool = False) -> dict:
    """``cellwet bench --suite train``: ``cellwet train-segmenter`` on two 41-frame DIC stacks of the
    bundled synthetic experiment (``cellwet synth --small --seed 2019``, rendered into ``out``; day
    1, 7 um chambers, PDMS and PEG) with their true masks, on ``jobs`` threads (default 2) against a
    2 min target, and the per-object F1 (IoU 0.5) of that model on the held-out day 3 (every 8th
    frame of its six DIC stacks) beside the classical DIC segmenter's. ``quick``: 11 frames per
    stack, every 20th held-out frame."""
    from cellwet.synth.experiment import SynthConfig, write_experiment

    jobs = 2 if jobs is None else int(jobs)
    outp = prepare_out_dir(out, force=force)
    exp = outp / "synthetic"
    t0 = time.perf_counter()
    write_experiment(exp, SynthConfig.small(), seed=2019)
    t_render = time.perf_counter() - t0
    pairs = [_dic_pair(exp, TRAIN_DAY, c) for c in TRAIN_STACKS]
    if quick:
        short = []
        for i, (img, msk) in enumerate(pairs):
            short.append((outp / f"train{i}.ome.tif", outp / f"train{i}_labels.ome.tif"))
            _first_frames(img, short[-1][0], 11)
            _first_frames(msk, short[-1][1], 11)
        pairs = short
    n_frames = [open_stack(p[0], require_pixel=False).n_frames for p in pairs]
    run = train_run([p[0] for p in pairs], [p[1] for p in pairs], outp / "model", jobs=jobs)
    every = 20 if quick else 8
    trained = held_out_f1(exp, outp / "model", every=every)
    classical = held_out_f1(exp, None, every=every)
    target_s = 120.0
    res = dict(training=dict(stacks=[str(p[0].name) for p in pairs], frames=n_frames, jobs=jobs, **run,
                             target_s=target_s, meets_target=run["wall_s"] < target_s),
               held_out=dict(day=HELD_OUT_DAY, every=every, trained=trained, classical=classical),
               render_s=t_render)
    lines = [f"train-segmenter on {len(pairs)} stacks of {' + '.join(map(str, n_frames))} frames "
             f"(synthetic day {TRAIN_DAY}: {', '.join(TRAIN_STACKS)}; true masks), --jobs {jobs}: "
             f"{run['wall_s']:.1f} s wall (target < {target_s:.0f} s: "
             f"{'met' if run['wall_s'] < target_s else 'NOT met'}), peak RSS {run['peak_rss_mb']:.0f} MB, "
             f"{run['n_training_pixels']} sampled pixels from {run['n_training_frames']} frames "
             f"(budget {run['samples']})", "",
             f"Held-out synthetic day {HELD_OUT_DAY} (every {every}th frame of its DIC stacks, per-object F1 "
             "at IoU 0.5 against the true masks):", ""]
    table = pd.DataFrame([dict(segmenter="trained (random forest)", **trained),
                          dict(segmenter="classical (dic, reconstruct)", **classical)])
    lines.append(markdown_table(table, {"segmenter": "{segmenter}", "frames": "{frames}", "F1": "{f1:.3f}",
                                        "mean IoU": "{mean_iou:.3f}"}))
    text = "\n".join(lines)
    atomic_write_text(outp / "bench_train.md", text + "\n")
    write_json(outp / "bench_train.json", provenance(command="bench train", results=res))
    return {"table": text, **res}
