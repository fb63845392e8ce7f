"""The analysis as Python calls: ``track``, ``segment``, ``contact`` and ``analyze``, each the
command of the same name without the command line. Keyword-only options with the commands' names
and defaults; each returns the tables the command writes, as pandas DataFrames with the same
columns, and writes no file unless ``out=`` names a folder (then it writes exactly what the command
writes there, and returns the tables it wrote).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis import pipeline, tracking
from cellwet.analysis.contact import DEFAULT_FOOTPRINT_EDGE
from cellwet.analysis.io import open_stack
from cellwet.analysis.segment import DEFAULT_DIC_METHOD, DEFAULT_SHEAR_ANGLE_DEG

__all__ = ["track", "segment", "contact", "TrackResult", "SegmentResult", "ContactResult"]


class TrackResult(NamedTuple):
    """What :func:`track` returns: ``tracks`` (tracks.csv) and ``cells`` (cells.csv)."""

    tracks: pd.DataFrame
    cells: pd.DataFrame


class SegmentResult(NamedTuple):
    """What :func:`segment` returns: ``objects`` (objects.csv) and ``labels`` (labels.tif, T x Y x X)."""

    objects: pd.DataFrame
    labels: np.ndarray


class ContactResult(NamedTuple):
    """What :func:`contact` returns: ``contact`` (contact.csv, per time point), ``cells`` (cells.csv,
    averaged per cell) and ``outlines`` (outlines.csv)."""

    contact: pd.DataFrame
    cells: pd.DataFrame
    outlines: pd.DataFrame


def read_csv_or_empty(path: Path) -> pd.DataFrame:
    """A CSV a command wrote; an empty table (written as a bare newline) as an empty frame."""
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def track(stack, *, modality: str = "dic", pixel_size_um: float | None = None,
          frame_interval_s: float | None = None, cell_diameter_um: float = 10.0, lag_s: float = 45.0,
          channel: int | None = None, series: int | None = None, masks=None, linker: str = "trackpy",
          segmenter: str = pipeline.CLASSICAL, cellpose_model=None, dic_method: str = DEFAULT_DIC_METHOD,
          shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG, z: int | None = None, z_project: str | None = None,
          out=None, force: bool = False) -> TrackResult:
    """Segment and track the cells of a time-lapse: ``cellwet track`` as a call.

    Parameters
    ----------
    stack : str or Path
        A TIFF / OME-TIFF / ImageJ stack (T x Y x X, or T x Z x Y x X with ``z`` or ``z_project``) or a
        folder of per-frame TIFFs.
    modality : {"dic", "phase", "fluorescence"}
        How the frames are segmented (default "dic").
    pixel_size_um, frame_interval_s : float, optional
        Pixel size (um) and frame interval (s); default the file's metadata (a conflict is an error).
    cell_diameter_um : float
        The cells' diameter (um, default 10): the segmentation's scale; the linking search range is
        0.8 of it per frame (at least 8 um), the encounter distance 1.2 of it (at least 12 um).
    lag_s : float
        Time between the positions that give V_x (s, default 45, the paper's).
    channel, series : int, optional
        Channel and series of a multi-channel / multi-series file, from 0.
    masks : str or Path, optional
        A label image (T x Y x X, the stack's shape) to track instead of segmenting.
    linker : {"trackpy", "laptrack"}
    segmenter, cellpose_model, dic_method, shear_angle_deg, z, z_project
        As the options of ``cellwet track`` (``cellwet track --help``).
    out : str or Path, optional
        A folder to write what ``cellwet track`` writes (tracks.csv, labels.tif, tracks.xml, cells.csv,
        run.json); ``force`` replaces a non-empty one. Without it nothing is written.

    Returns
    -------
    TrackResult
        ``tracks``: tracks.csv's columns ``frame, x, y, particle`` (px), ``t_s, x_um, y_um``,
        ``label``, ``area_px``, ``source_label``; ``cells``: cells.csv's (one row per filtered track
        segment: V_x, speed, ...; empty when no track passes the paper's filters).

    Examples
    --------
    >>> from cellwet.analysis import track
    >>> res = track("movie.ome.tif", modality="dic", pixel_size_um=0.65, frame_interval_s=15)  # doctest: +SKIP
    >>> res.tracks[["frame", "particle", "x_um", "y_um"]].head()  # doctest: +SKIP
    >>> res.cells["vx_um_per_s"].median()  # doctest: +SKIP
    """
    kw = dict(modality=modality, pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
              cell_diameter_um=cell_diameter_um, lag_s=lag_s, channel=channel, series=series,
              masks=None if masks is None else str(masks), linker=linker, segmenter=segmenter,
              cellpose_model=None if cellpose_model is None else str(cellpose_model), dic_method=dic_method,
              shear_angle_deg=shear_angle_deg, z=z, z_project=z_project)
    if out is not None:
        pipeline.track_stack(str(stack), out=str(out), force=force, **kw)
        return TrackResult(read_csv_or_empty(Path(out) / "tracks.csv"), read_csv_or_empty(Path(out) / "cells.csv"))
    if masks is not None and segmenter != pipeline.CLASSICAL:
        raise CellwetError(f"--segmenter {segmenter}: the segmentation is replaced by --masks; "
                                    "give one of them")
    seg, cp = pipeline.checked_segmenter(segmenter, kw["cellpose_model"])
    # the settings of cellwet track (pipeline.track_stack): search range and encounter distance
    # scale with the cell diameter
    settings = pipeline.TrackSettings(modality=modality, cell_diameter_um=cell_diameter_um, lag_s=lag_s,
                                      max_step_um=max(8.0, 0.8 * cell_diameter_um),
                                      encounter_distance_um=max(12.0, 1.2 * cell_diameter_um), linker=linker,
                                      segmenter=seg, cellpose_model=cp, dic_method=dic_method,
                                      shear_angle_deg=shear_angle_deg)
    tracks, info = pipeline.track_file(stack, settings=settings, pixel_size_um=pixel_size_um,
                                       frame_interval_s=frame_interval_s, channel=channel, series=series,
                                       masks=kw["masks"], z=z, z_project=z_project)
    _, cells = pipeline.filter_and_measure(tracks, settings=settings, frame_interval_s=info["frame_interval_s"])
    return TrackResult(tracks.reindex(columns=pipeline.TRACK_COLUMNS).reset_index(drop=True),
                       cells.reset_index(drop=True))


def segment(stack, *, modality: str = "dic", pixel_size_um: float | None = None, cell_diameter_um: float = 10.0,
            channel: int | None = None, series: int | None = None, segmenter: str = pipeline.CLASSICAL,
            cellpose_model=None, dic_method: str = DEFAULT_DIC_METHOD,
            shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG, z: int | None = None, z_project: str | None = None,
            out=None, force: bool = False) -> SegmentResult:
    """Segment the cells of an image or stack: ``cellwet segment`` as a call.

    Parameters
    ----------
    stack : str or Path
        A 2D image, a T x Y x X stack (TIFF / OME-TIFF) or a folder of per-frame TIFFs.
    modality, pixel_size_um, cell_diameter_um, channel, series, segmenter, cellpose_model, dic_method,
    shear_angle_deg, z, z_project
        As for :func:`track` (units um and degrees).
    out : str or Path, optional
        A folder to write labels.tif, objects.csv and run.json to; without it nothing is written.

    Returns
    -------
    SegmentResult
        ``objects``: objects.csv's columns ``frame, x, y, label, area_px, x_um, y_um, area_um2``, one
        row per object; ``labels``: the label frames, T x Y x X (0 = background).

    Examples
    --------
    >>> from cellwet.analysis import segment
    >>> objects, labels = segment("frame.tif", modality="phase", pixel_size_um=0.87,
    ...                           cell_diameter_um=50)  # doctest: +SKIP
    >>> objects.groupby("frame").size()  # doctest: +SKIP
    """
    if out is not None:
        import tifffile

        pipeline.segment_stack(str(stack), out=str(out), modality=modality, pixel_size_um=pixel_size_um,
                               cell_diameter_um=cell_diameter_um, force=force, channel=channel, series=series,
                               segmenter=segmenter, cellpose_model=cellpose_model, dic_method=dic_method,
                               shear_angle_deg=shear_angle_deg, z=z, z_project=z_project)
        labels = tifffile.imread(Path(out) / "labels.tif")
        return SegmentResult(read_csv_or_empty(Path(out) / "objects.csv"), labels.reshape((-1,) + labels.shape[-2:]))
    seg, cp = pipeline.checked_segmenter(segmenter, None if cellpose_model is None else str(cellpose_model))
    settings = pipeline.TrackSettings(modality=modality, cell_diameter_um=cell_diameter_um, segmenter=seg,
                                      cellpose_model=cp, dic_method=dic_method, shear_angle_deg=shear_angle_deg)
    with open_stack(stack, pixel_size_um=pixel_size_um, channel=channel, series=series,
                    sequence_axis="TZ") as st:
        pipeline.check_z_options(st, z=z, z_project=z_project)
        pipeline.check_scale(st, cell_diameter_um=cell_diameter_um)
        frames = [pipeline.segment_frame(st, t, settings=settings, z=z, z_project=z_project)
                  for t in range(st.n_frames)]
        px = st.pixel_size_um
    det = pd.concat([tracking.detect(f, t) for t, f in enumerate(frames)], ignore_index=True)
    det = det.assign(x_um=det["x"] * px, y_um=det["y"] * px, area_um2=det["area_px"] * px ** 2)
    return SegmentResult(det[pipeline.OBJECT_COLUMNS].reset_index(drop=True), pipeline.label_stack(frames))


def contact(top, bottom, *, pixel_size_um: float | None = None, channel: int | None = None,
            footprint_edge: str = DEFAULT_FOOTPRINT_EDGE, out=None, force: bool = False) -> ContactResult:
    """Contact areas of a top / bottom pair of confocal images: ``cellwet contact`` as a call.

    Parameters
    ----------
    top, bottom : str or Path
        The top and bottom confocal slices (2D images or T x Y x X stacks of the same size).
    pixel_size_um : float, optional
        Pixel size (um); default the files' metadata.
    channel : int, optional
        Channel of multi-channel files, from 0.
    footprint_edge : {"fit", "ridge", "threshold"}
        Where each footprint's edge is put (default "fit", at the membrane; docs/analysis.md).
    out : str or Path, optional
        A folder to write contact.csv, outlines.csv, cells.csv and run.json to; without it nothing is
        written.

    Returns
    -------
    ContactResult
        ``contact``: contact.csv (one row per matched cell and time point: areas in um^2,
        ``area_ratio_bottom_over_top``, ``area_ratio_top_over_bottom``, ``time_point``, ...);
        ``cells``: cells.csv (``cell, x_um, y_um, n_time_points, area_top_um2, area_bottom_um2``
        and both ratios, averaged over the first 3 time points); ``outlines``: outlines.csv.

    Examples
    --------
    >>> from cellwet.analysis import contact
    >>> res = contact("top.tif", "bottom.tif", pixel_size_um=0.1)  # doctest: +SKIP
    >>> res.cells["area_ratio_bottom_over_top"].median()  # doctest: +SKIP
    """
    if out is not None:
        pipeline.contact_pair(str(top), str(bottom), out=str(out), pixel_size_um=pixel_size_um, force=force,
                              channel=channel, footprint_edge=footprint_edge)
        o = Path(out)
        return ContactResult(*(read_csv_or_empty(o / f"{name}.csv") for name in ("contact", "cells", "outlines")))
    pipeline.contact_mod.check_footprint_edge(footprint_edge, name="footprint_edge")
    lines: list = []
    pairs = pipeline.contact_table(top, bottom, pixel_size_um=pixel_size_um, outlines_out=lines, channel=channel,
                                   footprint_edge=footprint_edge)
    return ContactResult(pairs, pipeline.average_over_time_points(pairs), pd.concat(lines, ignore_index=True))
