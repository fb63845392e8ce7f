"""How well an analysis of a synthetic experiment recovered its ground truth.

Three truths for a condition's mean V_x, each answering a different question:

``true_same_segments``
    The true positions of the cells the analysis kept, over the frames it kept (each detection
    paired with the nearest true cell of its frame): the error of the image analysis itself
    (localisation, and linking, since a segment that swaps cells swaps true positions too).
``true_filtered``
    The paper's filters (encounters, more than ``min_frames`` frames, chamber ends) applied to the
    true tracks with the analysis's own settings: what a perfect image analysis would report.
``true_all_cells``
    Every cell's mean V_x inside the chamber window (``truth/conditions.csv``): the population.
    It differs from ``true_filtered`` by the filters' selection (fast cells leave the window
    sooner and meet more cells), which is a property of the protocol, not of the images.

Link accuracy (:func:`cellwet.analysis.track_compare.compare_tracks`, detections paired within
5 um) is measured on the filtered tracks and, by :func:`raw_link_agreement`, on the raw ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from cellwet import CellwetError
from cellwet.analysis import tracking
from cellwet.analysis.pipeline import TrackSettings, filter_and_measure, load_json, track_file
from cellwet.analysis.track_compare import compare_tracks
from cellwet.outputs import markdown_table

PAIRING_UM = 5.0  # detections and true cells are paired within this distance (positions in um)
CONDITION = ["chamber_height_um", "bottom_coating", "chamber_length_um"]


def _truth_tracks(experiment: Path) -> pd.DataFrame:
    path = experiment / "truth" / "tracks.csv"
    if not path.exists():
        raise CellwetError(f"{path}: not found (evaluation needs a synthetic experiment's truth/)")
    t = pd.read_csv(path)
    return t.assign(particle=t["cell"], x_um=t["x_image_um"])


def same_segment_truth(tracks: pd.DataFrame, truth: pd.DataFrame, *, lag_s: float,
                       frame_interval_s: float) -> pd.DataFrame:
    """Per analysed segment: measured mean V_x and the true mean V_x over the same frames.

    Each detection is paired with the nearest true cell of its file and frame; the segment's
    true V_x is :func:`cellwet.analysis.tracking.velocities` on those true positions.
    """
    rows = []
    by_frame = dict(tuple(truth.groupby(["file", "frame"], sort=False)))
    for (f, fr), g in tracks.groupby(["file", "frame"], sort=True):
        t = by_frame.get((f, fr), truth.iloc[:0])
        d, i = cKDTree(t[["x_um", "y_um"]].to_numpy()).query(g[["x_um", "y_um"]].to_numpy())
        rows.append(g.assign(true_cell=t["cell"].to_numpy()[i], true_x_um=t["x_um"].to_numpy()[i],
                             true_y_um=t["y_um"].to_numpy()[i], pairing_distance_um=d))
    paired = pd.concat(rows, ignore_index=True)
    out = []
    for (f, s), g in paired.groupby(["file", "segment"], sort=True):
        meas = tracking.velocities(g, lag_s=lag_s, frame_interval_s=frame_interval_s)
        true = tracking.velocities(g.assign(x_um=g["true_x_um"], y_um=g["true_y_um"]), lag_s=lag_s,
                                   frame_interval_s=frame_interval_s)
        out.append({**{c: g[c].iloc[0] for c in CONDITION + ["day"]}, "file": f, "segment": s,
                    "true_cells": int(g["true_cell"].nunique()),
                    "vx_um_per_s": meas["vx_um_per_s"].mean(),
                    "true_vx_um_per_s": true["vx_um_per_s"].mean()})
    return pd.DataFrame(out)


def filtered_truth(truth: pd.DataFrame, manifest: pd.DataFrame, *, settings: TrackSettings,
                   frame_interval_s: float) -> pd.DataFrame:
    """Per true segment: the paper's filters applied to the true tracks (see module doc)."""
    out = []
    rows = manifest[manifest["kind"] == "dic"]
    for _, r in rows.iterrows():
        name = Path(r["path"]).name
        t = truth[truth["file"] == name]
        t = t.assign(t_s=t["frame"] * frame_interval_s)
        _, cells = filter_and_measure(t, settings=settings, frame_interval_s=frame_interval_s,
                                      chamber_x0_um=float(r["chamber_x0_um"]),
                                      chamber_length_um=float(r["chamber_length_um"]))
        if len(cells):
            out.append(cells.assign(file=name, **{c: r[c] for c in CONDITION + ["day"]}))
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame(columns=CONDITION)


def evaluate_recovery(experiment: str | Path, analysis: str | Path, *,
                      settings: TrackSettings | None = None) -> dict:
    """Compare an analysis folder with the truth of the synthetic experiment it analysed.

    Returns ``dict(conditions=DataFrame, links=dict)``. The conditions table has, per condition,
    ``n_segments``, ``mean_vx_um_per_s`` (the analysis) and for each truth ``T`` in
    ``same_segments, filtered, all_cells`` the value ``true_T_vx_um_per_s`` and the relative error
    ``error_vs_T`` (measured / true - 1).
    """
    experiment, analysis = Path(experiment), Path(analysis)
    settings = settings or TrackSettings()
    truth = _truth_tracks(experiment)
    manifest = pd.read_csv(experiment / "manifest.csv")
    tracks = pd.read_csv(analysis / "tracks.csv")
    dt = float(load_json(experiment / "truth" / "synth.json")["config"]["frame_interval_s"])
    seg = same_segment_truth(tracks, truth, lag_s=settings.lag_s, frame_interval_s=dt)
    filt = filtered_truth(truth, manifest, settings=settings, frame_interval_s=dt)
    pop = pd.read_csv(experiment / "truth" / "conditions.csv")
    cond = (seg.groupby(CONDITION)
            .agg(n_segments=("vx_um_per_s", "size"), mean_vx_um_per_s=("vx_um_per_s", "mean"),
                 true_same_segments_vx_um_per_s=("true_vx_um_per_s", "mean"),
                 segments_with_swapped_cells=("true_cells", lambda s: int((s > 1).sum())))
            .reset_index()
            .merge(filt.groupby(CONDITION).agg(n_true_filtered_segments=("vx_um_per_s", "size"),
                                               true_filtered_vx_um_per_s=("vx_um_per_s", "mean"))
                   .reset_index(), on=CONDITION, how="left")
            .merge(pop.rename(columns={"true_mean_vx_um_per_s": "true_all_cells_vx_um_per_s"}),
                   on=CONDITION, how="left"))
    for t in ("same_segments", "filtered", "all_cells"):
        cond[f"error_vs_{t}"] = cond["mean_vx_um_per_s"] / cond[f"true_{t}_vx_um_per_s"] - 1
    n, agreement = pooled_link_agreement((o, truth[truth["file"] == f]) for f, o in tracks.groupby("file"))
    return dict(conditions=cond, links=dict(true_links_in_filtered_tracks=n,
                                            link_agreement_filtered=agreement),
                selection=filter_selection(filt, pd.read_csv(experiment / "truth" / "cells.csv")))


def filter_selection(filtered: pd.DataFrame, cells: pd.DataFrame) -> dict:
    """Which true cells the paper's filters keep (``filtered``: :func:`filtered_truth`; ``cells``:
    ``truth/cells.csv``): the fraction kept, and the designed speed of the dropped cells over
    that of the kept ones."""
    ids = set(zip(filtered["file"], filtered["particle"]))
    kept = np.array([(f, c) in ids for f, c in zip(cells["file"], cells["cell"])])
    v = cells["speed_um_per_s"]
    return dict(fraction_of_cells_kept=float(kept.mean()),
                dropped_over_kept_speed=float(v[~kept].mean() / v[kept].mean()) if kept.any() and
                (~kept).any() else np.nan)


def pooled_link_agreement(pairs) -> tuple[int, float]:
    """Over (our tracks, true tracks) pairs, both in um: the number of true frame-to-frame links
    with both ends paired, and the fraction of them our tracks also link
    (:func:`cellwet.analysis.track_compare.compare_tracks` per pair, pooled by link count)."""
    n = agree = 0
    for ours, true in pairs:
        r = compare_tracks(ours.assign(x=ours["x_um"], y=ours["y_um"]),
                           true.assign(x=true["x_um"], y=true["y_um"]), max_distance_px=PAIRING_UM)
        if r["reference_links_compared"]:
            n += r["reference_links_compared"]
            agree += r["link_agreement"] * r["reference_links_compared"]
    return int(n), (agree / n if n else np.nan)


def raw_link_agreement(experiment: str | Path, *, settings: TrackSettings | None = None,
                       max_files: int | None = None) -> dict:
    """Link agreement of the raw tracks (before any filter) with every true link: segment and
    link each DIC stack again and compare with the truth."""
    experiment = Path(experiment)
    settings = settings or TrackSettings()
    truth = _truth_tracks(experiment)
    manifest = pd.read_csv(experiment / "manifest.csv")
    rows = manifest[manifest["kind"] == "dic"]
    if max_files is not None:
        rows = rows.iloc[:max_files]
    n, agreement = pooled_link_agreement(
        (track_file(experiment / path, settings=settings)[0], truth[truth["file"] == Path(path).name])
        for path in rows["path"])
    return dict(true_links_with_both_ends_detected=n, link_agreement_raw=agreement)


def recovery_section(recovery: dict) -> str:
    """Markdown: the conditions table of :func:`evaluate_recovery` and what each truth means."""
    c = recovery["conditions"].assign(
        **{k: 60 * recovery["conditions"][k] for k in
           ["mean_vx_um_per_s", "true_same_segments_vx_um_per_s", "true_filtered_vx_um_per_s",
            "true_all_cells_vx_um_per_s"]})
    table = markdown_table(c, {
        "height (um)": "{chamber_height_um:g}", "bottom": "{bottom_coating}",
        "segments": "{n_segments:d}", "measured V_x (um/min)": "{mean_vx_um_per_s:.3f}",
        "same segments": "{true_same_segments_vx_um_per_s:.3f} ({error_vs_same_segments:+.1%})",
        "filters on true tracks": "{true_filtered_vx_um_per_s:.3f} ({error_vs_filtered:+.1%})",
        "all cells": "{true_all_cells_vx_um_per_s:.3f} ({error_vs_all_cells:+.1%})"})
    links, sel = recovery["links"], recovery["selection"]
    return "\n".join([
        table, "",
        "Truth columns (measured / true - 1 in brackets): *same segments* = the true positions of "
        "the cells the analysis kept over the frames it kept (the error of the image analysis); "
        "*filters on true tracks* = the paper's encounter / 5-frame / chamber-end filters applied "
        "to the true tracks (a perfect image analysis); *all cells* = every cell in the chamber "
        "window (the population; the filters select against fast cells, which leave the window "
        "sooner and meet more cells).",
        "",
        f"Links: {links['link_agreement_filtered']:.1%} of the {links['true_links_in_filtered_tracks']} "
        f"true frame-to-frame links inside the filtered tracks are linked correctly.", "",
        f"Selection: on the true tracks the filters keep {sel['fraction_of_cells_kept']:.0%} of the "
        f"cells; the dropped cells' designed speed is {sel['dropped_over_kept_speed'] - 1:+.1%} "
        "relative to the kept ones.", ""])


def closed_loop(experiment: str | Path, analysis: str | Path) -> pd.DataFrame:
    """Per condition, what the analysis recovered beside the model values the experiment was
    rendered from (``truth/conditions.csv``): ``recovered_vx_um_per_s`` (the analysis's condition
    mean V_x) against ``model_speed_um_per_s`` (``speed_error`` = recovered / model - 1) and
    ``recovered_area_ratio`` (the median bottom/top area ratio) against
    ``model_contact_ratio_bottom_over_top`` (``ratio_error`` = recovered - model; NaN where either
    is missing)."""
    experiment, analysis = Path(experiment), Path(analysis)
    truth = pd.read_csv(experiment / "truth" / "conditions.csv")
    if "model_speed_um_per_s" not in truth:
        raise CellwetError(f"{experiment / 'truth' / 'conditions.csv'}: no model columns (an experiment "
                           "rendered before the model stage)")
    got = pd.read_csv(analysis / "conditions.csv")
    m = truth.merge(got, on=CONDITION, how="left")
    ratio = m["median_area_ratio_bottom_over_top"] if "median_area_ratio_bottom_over_top" in m \
        else pd.Series(np.nan, index=m.index)
    out = m[CONDITION + ["model_steady", "model_speed_um_per_s", "model_contact_ratio_bottom_over_top"]].assign(
        recovered_vx_um_per_s=m["mean_vx_um_per_s"], n_cells=m["n_cells"],
        recovered_area_ratio=ratio)
    out["speed_error"] = out["recovered_vx_um_per_s"] / out["model_speed_um_per_s"] - 1
    out["ratio_error"] = out["recovered_area_ratio"] - out["model_contact_ratio_bottom_over_top"]
    return out
