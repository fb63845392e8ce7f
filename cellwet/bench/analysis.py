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
