"""Tracks in TrackMate's XML format (Fiji: Plugins > Tracking > Load a TrackMate file), written with
:mod:`xml.etree.ElementTree`.

Positions are physical (``spatialunits="micron"``, ``timeunits="sec"``): ``POSITION_X = x_um``,
``POSITION_Y = y_um``, ``POSITION_T = t_s``, ``FRAME = frame``. One ``Spot`` per row of the tracks
table (IDs 0, 1, ... in the table's order by particle and frame); one ``Track`` per particle with
at least two spots, holding an ``Edge`` between each pair of consecutive spots (a gap the linker
bridged is one edge); ``RADIUS`` is the radius of the circle of the object's area (``area_px``),
``QUALITY`` is 1 (the objects are segmented, not detected with a score).

``Settings`` holds the elements TrackMate 7 writes, in its order and with its attribute names
(checked against a file TrackMate 7.11.1 wrote): ``ImageData`` (the image's file name and folder,
size, pixel size, voxel depth and frame interval), ``BasicSettings`` (the whole image),
``DetectorSettings`` (TrackMate's label image detector, ``LABEL_IMAGE_DETECTOR``: the spots are
the objects of ``labels.tif``, id = ``TRACK_ID + 1``), ``InitialSpotFilter``,
``SpotFilterCollection``, ``TrackerSettings`` (TrackMate's LAP tracker,
``SIMPLE_SPARSE_LAP_TRACKER``, with cellwet's linking range and gaps: the closest TrackMate
tracker to cellwet's linkers, trackpy or laptrack, which the ``Log`` names) and
``TrackFilterCollection``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError, __version__
from cellwet.outputs import atomic_write_bytes

TRACKMATE_VERSION = "7.11.1"  # the file-format version we write (TrackMate 7)

_SPOT_FEATURES = [("QUALITY", "Quality", "Quality", "QUALITY", "false"),
                  ("POSITION_X", "X", "X", "POSITION", "false"),
                  ("POSITION_Y", "Y", "Y", "POSITION", "false"),
                  ("POSITION_Z", "Z", "Z", "POSITION", "false"),
                  ("POSITION_T", "T", "T", "TIME", "false"),
                  ("FRAME", "Frame", "Frame", "NONE", "true"),
                  ("RADIUS", "Radius", "R", "LENGTH", "false"),
                  ("VISIBILITY", "Visibility", "Visibility", "NONE", "true"),
                  ("AREA", "Area", "Area", "AREA", "false")]
_EDGE_FEATURES = [("SPOT_SOURCE_ID", "Source spot ID", "Source ID", "NONE", "true"),
                  ("SPOT_TARGET_ID", "Target spot ID", "Target ID", "NONE", "true"),
                  ("LINK_COST", "Edge cost", "Cost", "COST", "false")]
_TRACK_FEATURES = [("TRACK_INDEX", "Track index", "Index", "NONE", "true"),
                   ("TRACK_ID", "Track ID", "ID", "NONE", "true"),
                   ("NUMBER_SPOTS", "Number of spots in track", "N spots", "NONE", "true"),
                   ("TRACK_DURATION", "Track duration", "Duration", "TIME", "false"),
                   ("TRACK_START", "Track start", "Track start", "TIME", "false"),
                   ("TRACK_STOP", "Track stop", "Track stop", "TIME", "false")]


def _num(v: float) -> str:
    return repr(float(v))


def _declare(parent: ET.Element, tag: str, features) -> None:
    el = ET.SubElement(parent, tag)
    for feature, name, short, dim, isint in features:
        ET.SubElement(el, "Feature", feature=feature, name=name, shortname=short, dimension=dim,
                      isint=isint)


def _tracker_settings(parent: ET.Element, *, max_step_um: float, gap_frames: int) -> None:
    """TrackMate's ``TrackerSettings`` of its simple LAP tracker: linking within ``max_step_um``,
    gap closing within the same distance across up to ``gap_frames`` missing frames (TrackMate's
    ``MAX_FRAME_GAP`` is the largest frame difference bridged, ``gap_frames + 1``), no splitting
    or merging."""
    d = _num(max_step_um)
    tr = ET.SubElement(parent, "TrackerSettings", TRACKER_NAME="SIMPLE_SPARSE_LAP_TRACKER",
                       CUTOFF_PERCENTILE="0.9", ALTERNATIVE_LINKING_COST_FACTOR="1.05",
                       BLOCKING_VALUE="Infinity")
    ET.SubElement(ET.SubElement(tr, "Linking", LINKING_MAX_DISTANCE=d), "FeaturePenalties")
    ET.SubElement(ET.SubElement(tr, "GapClosing", ALLOW_GAP_CLOSING="true" if gap_frames > 0 else "false",
                                GAP_CLOSING_MAX_DISTANCE=d, MAX_FRAME_GAP=str(int(gap_frames) + 1)),
                  "FeaturePenalties")
    ET.SubElement(ET.SubElement(tr, "TrackSplitting", ALLOW_TRACK_SPLITTING="false",
                                SPLITTING_MAX_DISTANCE=d), "FeaturePenalties")
    ET.SubElement(ET.SubElement(tr, "TrackMerging", ALLOW_TRACK_MERGING="false",
                                MERGING_MAX_DISTANCE=d), "FeaturePenalties")


def trackmate_tree(tracks: pd.DataFrame, *, pixel_size_um: float, frame_interval_s: float,
                   frame_shape: tuple[int, int], n_frames: int, image_path: str | Path | None = None,
                   linker: str = "trackpy", max_step_um: float = 8.0, gap_frames: int = 2) -> ET.ElementTree:
    """The TrackMate document of a tracks table.

    Parameters
    ----------
    tracks : DataFrame
        Columns ``frame, particle, x_um, y_um, t_s``, optional ``area_px``; not modified.
    pixel_size_um, frame_interval_s : float
        ``ImageData``'s ``pixelwidth`` = ``pixelheight`` and ``timeinterval``.
    frame_shape : (int, int)
        The frames' (rows, columns): ``ImageData``'s ``height``, ``width``.
    n_frames : int
        ``ImageData``'s ``nframes``.
    image_path : path, optional
        The image tracked: ``ImageData``'s ``filename`` and ``folder`` (absolute, with a trailing
        ``/``); empty without it.
    linker : str
        cellwet's linker (``trackpy`` or ``laptrack``), named in the ``Log``.
    max_step_um, gap_frames : float, int
        The linking search range per frame and the missing frames bridged (``TrackSettings``'s
        ``max_step_um``, ``gap_frames``; defaults theirs): ``TrackerSettings``.

    Returns
    -------
    ElementTree
        The ``TrackMate`` document (``Log``, ``Model``, ``Settings``, ``GUIState``).
    """
    need = ["frame", "particle", "x_um", "y_um", "t_s"]
    missing = [c for c in need if c not in tracks]
    if missing:
        raise CellwetError(f"TrackMate export: the tracks table lacks {', '.join(missing)}")
    t = tracks.sort_values(["particle", "frame"], kind="stable").reset_index(drop=True)
    area_um2 = (t["area_px"].to_numpy(float) * pixel_size_um ** 2 if "area_px" in t
                else np.full(len(t), np.nan))
    radius_um = np.where(np.isfinite(area_um2), np.sqrt(np.nan_to_num(area_um2) / np.pi), pixel_size_um)

    root = ET.Element("TrackMate", version=TRACKMATE_VERSION)
    ET.SubElement(root, "Log").text = (
        f"Written by cellwet {__version__} (cellwet track). Spots: the objects of labels.tif (label image "
        f"detector; id = TRACK_ID + 1). Tracks: linked by {linker} within {max_step_um:g} um per frame, "
        f"across up to {int(gap_frames)} missing frames (TrackerSettings: TrackMate's closest tracker).")
    model = ET.SubElement(root, "Model", spatialunits="micron", timeunits="sec")
    decl = ET.SubElement(model, "FeatureDeclarations")
    _declare(decl, "SpotFeatures", _SPOT_FEATURES)
    _declare(decl, "EdgeFeatures", _EDGE_FEATURES)
    _declare(decl, "TrackFeatures", _TRACK_FEATURES)

    all_spots = ET.SubElement(model, "AllSpots", nspots=str(len(t)))
    frames = t["frame"].to_numpy(int)
    for f in sorted(set(frames.tolist())):
        sif = ET.SubElement(all_spots, "SpotsInFrame", frame=str(f))
        for i in np.flatnonzero(frames == f):
            r = t.iloc[i]
            attrs = {"ID": str(i), "name": f"ID{i}", "POSITION_X": _num(r["x_um"]),
                     "POSITION_Y": _num(r["y_um"]), "POSITION_Z": "0", "FRAME": str(int(r["frame"])),
                     "POSITION_T": _num(r["t_s"]), "QUALITY": "1.0", "RADIUS": _num(radius_um[i]),
                     "VISIBILITY": "1"}
            if np.isfinite(area_um2[i]):
                attrs["AREA"] = _num(area_um2[i])
            ET.SubElement(sif, "Spot", attrs)

    all_tracks = ET.SubElement(model, "AllTracks")
    kept = []
    for index, (pid, g) in enumerate((p, g) for p, g in t.groupby("particle", sort=True) if len(g) > 1):
        ids = g.index.to_numpy()
        ts = g["t_s"].to_numpy(float)
        tr = ET.SubElement(all_tracks, "Track", name=f"Track_{int(pid)}", TRACK_ID=str(int(pid)),
                           TRACK_INDEX=str(index), NUMBER_SPOTS=str(len(g)),
                           TRACK_DURATION=_num(ts[-1] - ts[0]), TRACK_START=_num(ts[0]),
                           TRACK_STOP=_num(ts[-1]))
        for a, b in zip(ids[:-1], ids[1:]):
            ET.SubElement(tr, "Edge", SPOT_SOURCE_ID=str(int(a)), SPOT_TARGET_ID=str(int(b)),
                          LINK_COST="-1.0")
        kept.append(int(pid))
    filtered = ET.SubElement(model, "FilteredTracks")
    for pid in kept:
        ET.SubElement(filtered, "TrackID", TRACK_ID=str(pid))

    settings = ET.SubElement(root, "Settings")
    p = Path(image_path) if image_path is not None else None
    ny, nx = frame_shape
    ET.SubElement(settings, "ImageData", filename=p.name if p else "",
                  folder=str(p.parent.resolve()) + "/" if p else "", width=str(nx), height=str(ny),
                  nslices="1", nframes=str(n_frames), pixelwidth=_num(pixel_size_um),
                  pixelheight=_num(pixel_size_um), voxeldepth="1.0", timeinterval=_num(frame_interval_s))
    ET.SubElement(settings, "BasicSettings", xstart="0", xend=str(nx - 1), ystart="0", yend=str(ny - 1),
                  zstart="0", zend="0", tstart="0", tend=str(max(n_frames - 1, 0)))
    ET.SubElement(settings, "DetectorSettings", DETECTOR_NAME="LABEL_IMAGE_DETECTOR", TARGET_CHANNEL="1",
                  SIMPLIFY_CONTOURS="false")
    ET.SubElement(settings, "InitialSpotFilter", feature="QUALITY", value="0.0", isabove="true")
    ET.SubElement(settings, "SpotFilterCollection")
    _tracker_settings(settings, max_step_um=max_step_um, gap_frames=gap_frames)
    ET.SubElement(settings, "TrackFilterCollection")
    ET.SubElement(root, "GUIState", state="ConfigureViews")
    tree = ET.ElementTree(root)
    ET.indent(tree, space="  ")
    return tree


def write_trackmate_xml(path: str | Path, tracks: pd.DataFrame, **kw) -> None:
    """Write :func:`trackmate_tree` to ``path`` (atomically, UTF-8 with an XML declaration)."""
    import io

    buf = io.BytesIO()
    trackmate_tree(tracks, **kw).write(buf, encoding="UTF-8", xml_declaration=True)
    atomic_write_bytes(path, buf.getvalue() + b"\n")
