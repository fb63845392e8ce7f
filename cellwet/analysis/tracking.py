"""Detection, linking, the paper's track filters and velocities, over DataFrames with fixed
column names (trackpy's ``frame, x, y, particle`` in pixels, plus ``t_s, x_um, y_um``).

Linking is trackpy's (``trackpy.link``, a well-kept nearest-neighbour/subnet linker) with
``memory`` bridging gaps; the ids are then renumbered by first appearance (frame, then y, then
x), so the same input always gives the same ids. A linked table's objects take one label id per
track, ``particle + 1`` (:func:`label_by_track`, :func:`relabel_by_track`), as napari, TrackMate and
the Cell Tracking Challenge keep them.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from cellwet import CellwetError

DETECTION_COLUMNS = ["frame", "x", "y", "area_px", "label"]


def detect(labels: np.ndarray, frame: int) -> pd.DataFrame:
    """Centroids and areas of the objects of a labelled frame.

    Parameters
    ----------
    labels : 2D integer array
        0 = background, one id per object (not modified).
    frame : int
        The frame index written in the ``frame`` column.

    Returns
    -------
    DataFrame
        One row per object in increasing ``label`` order, columns :data:`DETECTION_COLUMNS`
        (``x, y``: the centroid in pixels, column and row; ``area_px``; typed, also when empty).
    """
    from skimage import measure

    p = measure.regionprops_table(labels, properties=("label", "centroid", "area"))
    # typed columns, so that a frame with no cells does not turn the concatenation into objects
    return pd.DataFrame({"frame": np.full(len(p["label"]), frame, dtype=np.int64),
                         "x": np.asarray(p["centroid-1"], dtype=float),
                         "y": np.asarray(p["centroid-0"], dtype=float),
                         "area_px": np.asarray(p["area"], dtype=float),
                         "label": np.asarray(p["label"], dtype=np.int64)},
                        columns=DETECTION_COLUMNS)


def label_by_track(tracks: pd.DataFrame) -> pd.DataFrame:
    """One label id per track: ``label = particle + 1`` (0 stays the background), the detection's
    id in its frame's label image kept as ``source_label``.

    Parameters
    ----------
    tracks : DataFrame
        A linked table (:func:`link`) with ``frame``, ``particle`` and ``label`` (the id in the
        label image the object was detected in); not modified.

    Returns
    -------
    DataFrame
        A copy with ``label`` (int64) = ``particle + 1`` and ``source_label`` (int64) the input's
        ``label``. Refused (:class:`~cellwet.CellwetError`) where a track holds two objects in one
        frame, which one id per track could not tell apart.
    """
    if tracks.duplicated(["frame", "particle"]).any():
        f, pid = tracks.loc[tracks.duplicated(["frame", "particle"]), ["frame", "particle"]].iloc[0]
        raise CellwetError(f"track {int(pid)} holds two objects in frame {int(f)}; expected one per frame")
    return tracks.assign(source_label=tracks["label"].astype(np.int64),
                         label=tracks["particle"].astype(np.int64) + 1)


def relabel_by_track(labels: np.ndarray, tracks: pd.DataFrame, *, frame: int) -> np.ndarray:
    """Frame ``frame`` of a label image with each object's id replaced by its track's
    (:func:`label_by_track`): ``source_label`` -> ``label``.

    Parameters
    ----------
    labels : 2D integer array
        The frame's label image, as detected (ids ``source_label``); not modified.
    tracks : DataFrame
        A table of :func:`label_by_track` (``frame, source_label, label``).
    frame : int
        Which frame of ``tracks`` ``labels`` is.

    Returns
    -------
    ndarray
        A new array of the shape of ``labels`` (int64): 0 = background, ``particle + 1`` on each
        object of the frame's rows; an id of ``labels`` that no row of the frame names is dropped
        (0): ``cellwet track`` links every object it detects, so none is.
    """
    from skimage.util import map_array

    rows = tracks[tracks["frame"] == frame]
    # writable copies: map_array's compiled loop refuses read-only buffers (pandas' copy-on-write views)
    return map_array(np.array(labels, dtype=np.int64), np.array(rows["source_label"], dtype=np.int64),
                     np.array(rows["label"], dtype=np.int64))


LINKERS = ("trackpy", "laptrack")


def link(detections: pd.DataFrame, *, search_range_px: float, memory: int = 2,
         linker: str = "trackpy") -> pd.DataFrame:
    """Link detections into tracks with trackpy (or laptrack); deterministic ids by first
    appearance.

    trackpy: where a crowded subnetwork is too large to solve exactly, trackpy's adaptive search
    shrinks the search range for that subnetwork (down to 0.2 of it) rather than give up; if even
    that fails the error names the range to lower. laptrack (``linker="laptrack"``, the optional
    extra ``laptrack``): the global linear-assignment linker of Jaqaman et al. 2008, frame to frame
    within ``search_range_px`` and gap closing over up to ``memory`` missing frames within the same
    range, no splitting or merging.
    """
    if linker not in LINKERS:
        raise CellwetError(f"--linker {linker!r}: expected one of {', '.join(LINKERS)}")
    if detections.empty:
        return detections.assign(particle=pd.Series(dtype=int))
    det = detections.sort_values(["frame", "y", "x"]).reset_index(drop=True)
    if linker == "laptrack":
        return _renumber(_link_laptrack(det, search_range_px=search_range_px, memory=memory))
    import trackpy
    from trackpy.linking.utils import SubnetOversizeException

    trackpy.quiet()
    with warnings.catch_warnings():
        # trackpy 0.7 sorts in place, which pandas >= 3.1 deprecates; that is trackpy's affair
        warnings.filterwarnings("ignore", message=".*inplace keyword.*", module="trackpy")
        warnings.filterwarnings("ignore", message=".*inplace keyword.*")
        try:
            linked = trackpy.link(det, search_range=search_range_px, memory=memory,
                                  adaptive_stop=0.2 * search_range_px, adaptive_step=0.9)
        except SubnetOversizeException as e:
            raise CellwetError(f"linking: too many candidate links ({e}); the search range "
                               f"{search_range_px:.1f} px is too large for this density of "
                               f"detections (lower the maximum step)") from None
    return _renumber(linked)


def _renumber(linked: pd.DataFrame) -> pd.DataFrame:
    """Particle ids 0, 1, ... by first appearance (frame, then y, then x); rows by particle, frame."""
    first = linked.sort_values(["frame", "y", "x"]).drop_duplicates("particle")
    remap = {p: i for i, p in enumerate(first["particle"])}
    linked = linked.assign(particle=linked["particle"].map(remap).astype(int))
    return linked.sort_values(["particle", "frame"]).reset_index(drop=True)


def _link_laptrack(det: pd.DataFrame, *, search_range_px: float, memory: int) -> pd.DataFrame:
    try:
        from laptrack import LapTrack
    except ImportError:
        raise CellwetError("--linker laptrack: laptrack is not installed; install the optional extra "
                           "(pip install 'cellwet[laptrack]') or use --linker trackpy") from None
    r2 = float(search_range_px) ** 2
    # laptrack's gap_closing_max_frame_count is the largest frame difference it bridges (2: one
    # missing frame); trackpy's memory is the number of missing frames (memory + 1 frames apart)
    lt = LapTrack(metric="sqeuclidean", cutoff=r2, gap_closing_metric="sqeuclidean",
                  gap_closing_cutoff=r2 if memory > 0 else False,
                  gap_closing_max_frame_count=max(memory + 1, 1), splitting_cutoff=False,
                  merging_cutoff=False)
    coords = det[["frame", "y", "x"]].assign(_row=np.arange(len(det)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # laptrack's and its dependencies' deprecations
        track_df, _, _ = lt.predict_dataframe(coords, coordinate_cols=["y", "x"], frame_col="frame",
                                              only_coordinate_cols=False)
    pid = pd.Series(track_df["track_id"].to_numpy(), index=track_df["_row"].to_numpy())
    if len(pid) != len(det) or pid.index.duplicated().any():
        raise CellwetError(f"--linker laptrack: returned {len(pid)} linked detections for "
                           f"{len(det)}; expected each detection once")
    return det.assign(particle=pid.sort_index().to_numpy().astype(int))


def add_physical(tracks: pd.DataFrame, *, pixel_size_um: float, frame_interval_s: float) -> pd.DataFrame:
    """Add t_s, x_um, y_um (a new frame; the input is not modified)."""
    return tracks.assign(t_s=tracks["frame"] * frame_interval_s, x_um=tracks["x"] * pixel_size_um,
                         y_um=tracks["y"] * pixel_size_um)


def flag_encounters(tracks: pd.DataFrame, *, encounter_distance_um: float,
                    merge_area_factor: float = 1.6, min_area_factor: float | None = None,
                    area_jump_factor: float | None = None) -> pd.DataFrame:
    """Mark detections involved in an encounter (column ``encounter``).

    An encounter is a detection closer than ``encounter_distance_um`` to another in the same
    frame, or one whose area exceeds ``merge_area_factor`` times its track's median area (two
    cells segmented as one). Optional, off by default: an area below ``min_area_factor`` times the
    median, or changed by more than ``area_jump_factor`` (either way) from the track's previous
    detection. On the bundled experiment of the default model (slow cells, 7.5 s frames) the
    options 1.3 / 1/1.3 / 1.3 catch the merges that moved two conditions' V_x by 7-8%; on the real
    T98G phase-contrast movie (10 min frames, cells changing shape between frames) they cut the
    kept segments from 25 to 15, so they are not the default
    (docs/investigations/2026-12-24-slow-peg-speed-error.md).
    """
    out = tracks.copy()
    enc = np.zeros(len(out), dtype=bool)
    xy = out[["x_um", "y_um"]].to_numpy()
    for _, idx in out.groupby("frame").indices.items():
        if len(idx) < 2:
            continue
        p = xy[idx]
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        np.fill_diagonal(d, np.inf)
        enc[idx] |= d.min(axis=1) < encounter_distance_um
    if "area_px" in out and len(out):
        a = out["area_px"].to_numpy(dtype=float)
        rel = a / out.groupby("particle")["area_px"].transform("median").to_numpy(dtype=float)
        enc |= rel > merge_area_factor
        if min_area_factor is not None:
            enc |= rel < min_area_factor
        if area_jump_factor is not None:
            pid = out["particle"].to_numpy()
            order = np.lexsort((out["frame"].to_numpy(), pid))  # positions by track, then frame
            same = np.r_[False, pid[order][1:] == pid[order][:-1]]
            ratio = np.ones(len(a))
            ratio[1:] = a[order][1:] / a[order][:-1]
            jumped = np.zeros(len(a), dtype=bool)
            jumped[order] = same & ((ratio > area_jump_factor) | (ratio < 1.0 / area_jump_factor))
            enc |= jumped
    out["encounter"] = enc
    return out


def cut_segments(tracks: pd.DataFrame, *, min_frames: int = 5) -> pd.DataFrame:
    """Cut each track at encounters and at frame gaps; keep runs of more than ``min_frames``
    consecutive encounter-free frames (the paper: cells that moved more than 5 frames without
    encountering another cell). Adds ``segment`` (a new id per kept run)."""
    kept = []
    seg_id = 0
    for pid, g in tracks.sort_values(["particle", "frame"]).groupby("particle", sort=True):
        ok = ~g["encounter"].to_numpy()
        frames = g["frame"].to_numpy()
        run_start = None
        for i in range(len(g) + 1):
            good = i < len(g) and ok[i] and (run_start is None or frames[i] == frames[i - 1] + 1)
            if good and run_start is None:
                run_start = i
            elif not good and run_start is not None:
                if i - run_start > min_frames:
                    kept.append(g.iloc[run_start:i].assign(segment=seg_id))
                    seg_id += 1
                run_start = i if (i < len(g) and ok[i]) else None
    if not kept:
        return tracks.iloc[0:0].assign(segment=pd.Series(dtype=int))
    return pd.concat(kept, ignore_index=True)


def exclude_chamber_ends(tracks: pd.DataFrame, *, chamber_x0_um: float, chamber_length_um: float,
                         margin_um: float = 30.0) -> pd.DataFrame:
    """Drop positions closer than ``margin_um`` to either chamber end (the ends that meet the
    flow-through channels); the chamber runs along x from ``chamber_x0_um``."""
    lo = chamber_x0_um + margin_um
    hi = chamber_x0_um + chamber_length_um - margin_um
    if hi <= lo:
        raise CellwetError(f"chamber_length_um = {chamber_length_um:g}: shorter than twice the "
                           f"{margin_um:g} um end margin")
    return tracks[(tracks["x_um"] >= lo) & (tracks["x_um"] <= hi)].copy()


def velocities(tracks: pd.DataFrame, *, lag_s: float = 45.0, frame_interval_s: float,
               id_column: str = "segment") -> pd.DataFrame:
    """V_x(t) and V_y(t) from positions ``lag_s`` apart within each track: one row per pair
    (``t_s`` the start), columns vx_um_per_s, vy_um_per_s, speed_um_per_s."""
    lag = int(round(lag_s / frame_interval_s))
    if lag < 1:
        raise CellwetError(f"lag_s = {lag_s:g} s is shorter than the frame interval "
                           f"{frame_interval_s:g} s; pass --lag-s (a multiple of the interval)")
    columns = [id_column, "frame", "t_s", "vx_um_per_s", "vy_um_per_s", "speed_um_per_s"]
    dt = lag * frame_interval_s
    parts = []
    for pid, g in tracks.groupby(id_column, sort=True):
        g = g.sort_values("frame")
        fr = g["frame"].to_numpy()
        if len(np.unique(fr)) != len(fr):
            raise CellwetError(f"velocities: track {pid!r} has two positions in one frame; expected one per frame")
        x, y = g["x_um"].to_numpy(), g["y_um"].to_numpy()
        j = np.searchsorted(fr, fr + lag)  # the position lag frames on, where the track has one
        i = np.flatnonzero((j < len(fr)) & (fr[np.minimum(j, len(fr) - 1)] == fr + lag))
        j = j[i]
        dx, dy = x[j] - x[i], y[j] - y[i]
        parts.append(pd.DataFrame({id_column: [pid] * len(i), "frame": fr[i], "t_s": fr[i] * frame_interval_s,
                                   "vx_um_per_s": dx / dt, "vy_um_per_s": dy / dt,
                                   "speed_um_per_s": np.hypot(dx, dy) / dt}))
    parts = [q for q in parts if len(q)]
    if not parts:
        return pd.DataFrame(columns=columns)
    return pd.concat(parts, ignore_index=True)[columns]


def per_cell_metrics(tracks: pd.DataFrame, vel: pd.DataFrame, *, id_column: str = "segment",
                     gradient_direction: tuple[float, float] = (1.0, 0.0)) -> pd.DataFrame:
    """Per cell (track segment): mean V_x, mean speed, and chemotaxis metrics.

    ``fmi_x`` forward migration index = net displacement along the gradient / path length;
    ``directness`` = net displacement / path length; ``chemotactic_index`` = cosine of the angle
    between the net displacement and the gradient.
    """
    gx, gy = gradient_direction
    norm = np.hypot(gx, gy)
    gx, gy = gx / norm, gy / norm
    v = vel.groupby(id_column).agg(vx_um_per_s=("vx_um_per_s", "mean"),
                                   speed_um_per_s=("speed_um_per_s", "mean"),
                                   n_velocities=("vx_um_per_s", "size"))
    rows = []
    for pid, g in tracks.groupby(id_column, sort=True):
        g = g.sort_values("frame")
        x, y = g["x_um"].to_numpy(), g["y_um"].to_numpy()
        path = float(np.hypot(np.diff(x), np.diff(y)).sum())
        dx, dy = x[-1] - x[0], y[-1] - y[0]
        net = float(np.hypot(dx, dy))
        rows.append(dict(**{id_column: pid}, particle=int(g["particle"].iloc[0]), n_frames=len(g),
                         duration_s=float(g["t_s"].iloc[-1] - g["t_s"].iloc[0]),
                         x_mean_um=float(x.mean()), y_mean_um=float(y.mean()),
                         path_length_um=path, net_displacement_um=net,
                         fmi_x=(dx * gx + dy * gy) / path if path > 0 else np.nan,
                         directness=net / path if path > 0 else np.nan,
                         chemotactic_index=(dx * gx + dy * gy) / net if net > 0 else np.nan))
    cells = pd.DataFrame(rows)
    if cells.empty:
        return cells
    return cells.join(v, on=id_column)
