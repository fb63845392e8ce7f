"""Whole-file analysis and the manifest: what ``cellwet track`` and ``contact`` run, and the
per-file tables that ``cellwet analyze`` (:mod:`cellwet.workflows.analyze`) gathers into statistics
and a report. Files -> arrays -> tables."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis import contact as contact_mod
from cellwet.analysis import tracking
from cellwet.analysis.io import open_stack, reconcile
from cellwet.analysis.segment import segment
from cellwet.outputs import prepare_out_dir, provenance, write_csv, write_json

MANIFEST_COLUMNS = ["path", "kind", "day", "chamber_height_um", "bottom_coating",
                    "chamber_length_um", "pixel_size_um", "frame_interval_s"]
KINDS = ("dic", "confocal_top", "confocal_bottom", "zstack")


@dataclass(frozen=True)
class TrackSettings:
    """The analysis parameters, recorded in every output."""

    modality: str = "dic"
    cell_diameter_um: float = 10.0
    max_step_um: float = 8.0  # linking search range per frame
    gap_frames: int = 2  # gaps bridged by the linker
    encounter_distance_um: float = 12.0
    min_frames: int = 5  # keep cells that moved more than this many frames without encounters
    lag_s: float = 45.0
    end_margin_um: float = 30.0

    def __post_init__(self):
        for k, v in asdict(self).items():
            if k != "modality" and not (isinstance(v, (int, float)) and v >= 0):
                raise CellwetError(f"analysis setting {k}: expected a number >= 0, got {v!r}")


def track_file(path: str | Path, *, settings: TrackSettings, pixel_size_um: float | None = None,
               frame_interval_s: float | None = None) -> tuple[pd.DataFrame, dict]:
    """Segment every frame of a stack and link the cells. Returns (tracks, info)."""
    stack = open_stack(path, pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                       require_time=True)
    if stack.n_frames < 2:
        raise CellwetError(f"{path}: a time-lapse needs at least 2 frames, found {stack.n_frames}")
    px = stack.pixel_size_um
    dets = []
    empty_frames = 0
    for t in range(stack.n_frames):
        lab = segment(stack.frame(t), modality=settings.modality, pixel_size_um=px,
                      cell_diameter_um=settings.cell_diameter_um)
        d = tracking.detect(lab, t)
        empty_frames += d.empty
        dets.append(d)
    det = pd.concat(dets, ignore_index=True)
    try:
        tracks = tracking.link(det, search_range_px=settings.max_step_um / px,
                               memory=settings.gap_frames)
    except CellwetError as e:
        raise CellwetError(f"{path}: {e}") from None
    tracks = tracking.add_physical(tracks, pixel_size_um=px, frame_interval_s=stack.frame_interval_s)
    info = dict(path=str(path), axes=stack.axes, n_frames=stack.n_frames, pixel_size_um=px,
                frame_interval_s=stack.frame_interval_s, n_detections=len(det),
                empty_frames=int(empty_frames), frame_shape=list(stack.frame_shape))
    return tracks, info


def filter_and_measure(tracks: pd.DataFrame, *, settings: TrackSettings, frame_interval_s: float,
                       chamber_x0_um: float | None = None,
                       chamber_length_um: float | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The paper's filters (encounters, > min_frames, chamber ends), then V_x and per-cell
    metrics. Returns (filtered tracks, cells)."""
    if tracks.empty:
        return tracks.assign(segment=pd.Series(dtype=int)), pd.DataFrame()
    t = tracking.flag_encounters(tracks, encounter_distance_um=settings.encounter_distance_um)
    if chamber_length_um is not None and np.isfinite(chamber_length_um):
        t = tracking.exclude_chamber_ends(t, chamber_x0_um=chamber_x0_um or 0.0,
                                          chamber_length_um=chamber_length_um,
                                          margin_um=settings.end_margin_um)
    seg = tracking.cut_segments(t, min_frames=settings.min_frames)
    if seg.empty:
        return seg, pd.DataFrame()
    vel = tracking.velocities(seg, lag_s=settings.lag_s, frame_interval_s=frame_interval_s)
    cells = tracking.per_cell_metrics(seg, vel)
    return seg, cells


def track_stack(stack: str, *, out: str, modality: str = "dic", pixel_size_um: float | None = None,
                frame_interval_s: float | None = None, cell_diameter_um: float = 10.0,
                lag_s: float = 45.0, force: bool = False) -> dict:
    """``cellwet track``: tracks.csv (trackpy columns + physical), cells.csv, run.json."""
    settings = TrackSettings(modality=modality, cell_diameter_um=cell_diameter_um, lag_s=lag_s,
                             max_step_um=max(8.0, 0.8 * cell_diameter_um),
                             encounter_distance_um=max(12.0, 1.2 * cell_diameter_um))
    tracks, info = track_file(stack, settings=settings, pixel_size_um=pixel_size_um,
                              frame_interval_s=frame_interval_s)
    seg, cells = filter_and_measure(tracks, settings=settings,
                                    frame_interval_s=info["frame_interval_s"])
    outp = prepare_out_dir(out, force=force)
    cols = ["frame", "x", "y", "particle", "t_s", "x_um", "y_um", "area_px"]
    write_csv(outp / "tracks.csv", tracks[cols])
    write_csv(outp / "cells.csv", cells)
    write_json(outp / "run.json", provenance(command="track", input=info,
                                             settings=asdict(settings)))
    return dict(n_tracks=int(tracks["particle"].nunique()) if len(tracks) else 0,
                n_frames=info["n_frames"], n_cells=len(cells))


def contact_table(top_path, bottom_path, *, pixel_size_um: float | None = None,
                  cell_diameter_um: float = 10.0, outlines_out: list | None = None) -> pd.DataFrame:
    """Matched contact areas for one top/bottom pair of files (2D images or T x Y x X); the
    outlines of the matched cells are appended to ``outlines_out`` when given."""
    st = open_stack(top_path, pixel_size_um=pixel_size_um)
    sb = open_stack(bottom_path, pixel_size_um=pixel_size_um)
    px = reconcile("pixel size (um)", st.pixel_size_um, sb.pixel_size_um, f"{top_path} vs {bottom_path}")
    if st.n_frames != sb.n_frames or st.frame_shape != sb.frame_shape:
        raise CellwetError(f"{top_path} and {bottom_path}: top and bottom must have the same frames "
                           f"and size ({st.n_frames}x{st.frame_shape} vs {sb.n_frames}x{sb.frame_shape})")
    rows, lines = [], []
    for t in range(st.n_frames):
        df, ol = contact_mod.contact_areas(st.frame(t), sb.frame(t), pixel_size_um=px,
                                           cell_diameter_um=cell_diameter_um, with_outlines=True)
        rows.append(df.assign(time_point=t))
        lines.append(ol.assign(time_point=t))
    if outlines_out is not None:
        outlines_out.append(pd.concat(lines, ignore_index=True))
    return pd.concat(rows, ignore_index=True)


def average_over_time_points(pairs: pd.DataFrame, *, max_distance_um: float = 8.0,
                             n_time_points: int = 3) -> pd.DataFrame:
    """Link matched cells across time points by nearest position and average their ratios over
    the first ``n_time_points`` (the paper: 3 per cell)."""
    if pairs.empty:
        return pd.DataFrame(columns=["cell", "x_um", "y_um", "n_time_points", "area_top_um2",
                                     "area_bottom_um2", "area_ratio_bottom_over_top",
                                     "area_ratio_top_over_bottom"])
    pairs = pairs[pairs["time_point"] < pairs["time_point"].min() + n_time_points]
    first_t = pairs["time_point"].min()
    base = pairs[pairs["time_point"] == first_t].reset_index(drop=True)
    assigned = []
    for t, g in pairs.groupby("time_point"):
        for i, r in g.iterrows():
            d = np.hypot(base.x_um - r.x_um, base.y_um - r.y_um)
            j = int(d.idxmin())
            if d[j] <= max_distance_um:
                assigned.append((j, i))
    rows = []
    idx = pd.DataFrame(assigned, columns=["cell", "row"])
    for cell, g in idx.groupby("cell"):
        sub = pairs.loc[g["row"]]
        rows.append(dict(cell=int(cell), x_um=sub.x_um.mean(), y_um=sub.y_um.mean(),
                         n_time_points=int(sub.time_point.nunique()),
                         area_top_um2=sub.area_top_um2.mean(),
                         area_bottom_um2=sub.area_bottom_um2.mean(),
                         area_ratio_bottom_over_top=sub.area_ratio_bottom_over_top.mean(),
                         area_ratio_top_over_bottom=sub.area_ratio_top_over_bottom.mean()))
    return pd.DataFrame(rows)


def contact_pair(top: str, bottom: str, *, out: str, pixel_size_um: float | None = None,
                 force: bool = False) -> dict:
    """``cellwet contact``: contact.csv (per time point) and cells.csv (averaged per cell)."""
    lines: list = []
    pairs = contact_table(top, bottom, pixel_size_um=pixel_size_um, outlines_out=lines)
    cells = average_over_time_points(pairs)
    outp = prepare_out_dir(out, force=force)
    write_csv(outp / "contact.csv", pairs)
    write_csv(outp / "outlines.csv", pd.concat(lines, ignore_index=True))
    write_csv(outp / "cells.csv", cells)
    write_json(outp / "run.json", provenance(command="contact", top=str(top), bottom=str(bottom)))
    return dict(n_cells=len(cells))


# ---------------------------------------------------------------------------------------------
def read_manifest(path: str | Path) -> pd.DataFrame:
    """Read and check a manifest; paths resolve against the manifest's folder."""
    path = Path(path)
    if not path.is_file():
        raise CellwetError(f"manifest {path}: not found")
    try:
        m = pd.read_csv(path)
    except Exception as exc:
        raise CellwetError(f"manifest {path}: not a readable CSV ({exc})") from None
    missing = [c for c in MANIFEST_COLUMNS if c not in m.columns]
    if missing:
        raise CellwetError(f"manifest {path}: missing column(s) {', '.join(missing)}; "
                           f"expected {', '.join(MANIFEST_COLUMNS)}")
    bad = m[~m["kind"].isin(KINDS)]
    if len(bad):
        raise CellwetError(f"manifest {path}, row {bad.index[0] + 2}: kind {bad['kind'].iloc[0]!r} "
                           f"is not one of {', '.join(KINDS)}")
    for col in ("chamber_height_um", "chamber_length_um", "pixel_size_um", "frame_interval_s"):
        vals = pd.to_numeric(m[col], errors="coerce")
        wrong = m[col].notna() & vals.isna()
        if wrong.any():
            raise CellwetError(f"manifest {path}, row {int(np.flatnonzero(wrong)[0]) + 2}: {col} = "
                               f"{m[col][wrong].iloc[0]!r} is not a number")
        m[col] = vals
    m["path"] = [str((path.parent / p).resolve()) if not Path(p).is_absolute() else p for p in m["path"]]
    for p in m["path"]:
        if not Path(p).exists():
            raise CellwetError(f"manifest {path}: image file {p} not found")
    if "chamber_x0_um" not in m:
        m["chamber_x0_um"] = 0.0
    if "sample" not in m:
        m["sample"] = ""
    return m


def load_json(path) -> dict:
    return json.loads(Path(path).read_text())
