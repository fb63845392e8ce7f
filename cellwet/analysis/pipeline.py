"""Whole-file analysis and the manifest: what ``cellwet track`` and ``contact`` run, and the
per-file tables that ``cellwet analyze`` (:mod:`cellwet.workflows.analyze`) gathers into statistics
and a report. Files -> arrays -> tables."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis import contact as contact_mod
from cellwet.analysis import tracking
from cellwet.analysis.io import (PLAIN_4D_NOTE, Stack, check_finite_plane, check_label_dtype, check_label_file,
                                 check_label_ids, check_positive_option, open_stack, reconcile, write_ome_tiff)
from cellwet.analysis.segment import (DEFAULT_DIC_METHOD, DEFAULT_SHEAR_ANGLE_DEG, MODALITIES, check_dic_options,
                                      segment)
from cellwet.analysis import trainable
from cellwet.analysis.cellpose_seg import CELLPOSE, cellpose_labels, check_cellpose
from cellwet.analysis.provenance import run_record, settings_record, sha256_file
from cellwet.analysis.trackmate import write_trackmate_xml
from cellwet.analysis.trainable import MODEL_FILE, load_model, predict_labels
from cellwet.outputs import OutDir, is_blank, provenance, read_table, write_csv, write_json
from cellwet.progress import progress

MANIFEST_COLUMNS = ["path", "kind", "day", "chamber_height_um", "bottom_coating",
                    "chamber_length_um", "pixel_size_um", "frame_interval_s"]
# the time-lapse kinds: tracked, each segmented with its own settings (``analyze --config``)
TRACKED_KINDS = ("dic", "phase", "fluorescence")
KINDS = TRACKED_KINDS + ("confocal_top", "confocal_bottom", "zstack")
CLASSICAL = "classical"
# how track and segment make one plane of each time point of a T x Z x Y x X stack (--z-project)
Z_PROJECTIONS = ("max", "mean")
# the median training cell's diameter must lie in this range (um): outside it the pixel size is wrong
TRAINING_CELL_UM = (1.0, 1000.0)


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
    linker: str = "trackpy"  # or "laptrack" (the optional extra)
    segmenter: str = CLASSICAL  # or a model folder of ``cellwet train-segmenter``, or "cellpose"
    cellpose_model: str | None = None  # the weights file of segmenter = "cellpose"
    # modality "dic", classical segmenter: integrate the shear relief back to a thickness
    # ("reconstruct") or threshold its texture ("texture"); the microscope's shear direction
    dic_method: str = DEFAULT_DIC_METHOD
    shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG

    def __post_init__(self):
        if self.modality not in MODALITIES:
            raise CellwetError(f"modality {self.modality!r}: expected one of {', '.join(MODALITIES)}")
        check_dic_options(self.dic_method, self.shear_angle_deg)
        if self.linker not in tracking.LINKERS:
            raise CellwetError(f"--linker {self.linker!r}: expected one of {', '.join(tracking.LINKERS)}")
        flag = {"cell_diameter_um": "--cell-diameter-um", "lag_s": "--lag-s"}
        for k, v in asdict(self).items():
            if k in ("modality", "linker", "segmenter", "cellpose_model", "dic_method", "shear_angle_deg"):
                continue
            name = flag.get(k, f"analysis setting {k}")
            if k in ("gap_frames", "min_frames"):
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise CellwetError(f"{name}: expected an integer >= 0, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CellwetError(f"{name}: expected a finite number, got {v!r}")
            if k in ("cell_diameter_um", "max_step_um", "lag_s") and not v > 0:
                raise CellwetError(f"{name}: expected a positive number, got {v!r}")
            if not v >= 0:
                raise CellwetError(f"{name}: expected a number >= 0, got {v!r}")


def check_scale(stack, *, cell_diameter_um: float, what: str = "",
                diameter_from: str = "--cell-diameter-um") -> None:
    """Refuse a pixel size at which the cell diameter is not a plausible number of pixels (a
    wrong unit or a typo gives nonsense, or a failure deep in the segmentation); ``diameter_from``
    names where the diameter came from in the message."""
    px = stack.pixel_size_um
    d_px = cell_diameter_um / px
    src = stack.pixel_size_source or "the file metadata"
    if min(stack.frame_shape) < 8:
        raise CellwetError(f"{stack.path}: frames of {stack.frame_shape[1]}x{stack.frame_shape[0]} px "
                           "are too small to segment (expected at least 8 px each way)")
    if d_px < 3:
        raise CellwetError(f"{stack.path}: a {cell_diameter_um:g} um cell spans {d_px:.3g} px at the "
                           f"pixel size {px:g} um (from {src}); expected at least 3 px: check the "
                           f"pixel size or {diameter_from}")
    if d_px > max(stack.frame_shape):
        raise CellwetError(f"{stack.path}: a {cell_diameter_um:g} um cell spans {d_px:.3g} px at the "
                           f"pixel size {px:g} um (from {src}), more than the "
                           f"{stack.frame_shape[1]}x{stack.frame_shape[0]} px frame: check the pixel "
                           f"size (in um) or {diameter_from}")


def checked_frame(stack, t: int, z: int = 0) -> np.ndarray:
    """Frame ``t`` of ``stack``, refused with the file and frame named when it holds NaN or inf."""
    a = stack.frame(t, z)
    check_finite_plane(a, f"{stack.path}, frame {t}{f', z {z}' if z else ''}")
    return a


def check_z_options(stack, *, z: int | None = None, z_project: str | None = None,
                    via: str | None = None) -> None:
    """Refuse a z choice that does not fit the stack, naming the file and its z size: a T x Z x Y x X
    stack needs ``z`` (a slice, from 0) or ``z_project`` (max or mean of the slices); a stack of one
    plane per time point takes neither (an option that would do nothing is refused). ``via``: where
    the choice came from, named in the refusals: None for the command line's ``--z`` and
    ``--z-project``, or a manifest row (``"manifest M, row R"``) for its columns ``z`` and
    ``z_project`` (``cellwet analyze``)."""
    zo, po = ("--z", "--z-project") if via is None else ("z =", "z_project =")
    pre = "" if via is None else f"{via}: "
    if z is not None and (isinstance(z, bool) or not isinstance(z, (int, np.integer)) or z < 0):
        raise CellwetError(f"{pre}{zo.rstrip(' =')}: expected an integer >= 0, got {z!r}")
    if z_project is not None and z_project not in Z_PROJECTIONS:
        raise CellwetError(f"{pre}{po} {z_project!r}: expected one of {', '.join(Z_PROJECTIONS)}")
    if z is not None and z_project is not None:
        raise CellwetError(f"{pre}{zo} {z} and {po} {z_project}: give one of them (a slice or a projection)")
    n = stack.n_slices
    plain = "; the file names no axes: read as T x Z" if PLAIN_4D_NOTE in stack.notes else ""
    if n > 1 and z is None and z_project is None:
        how = (f"choose one with --z 0..{n - 1} or a projection with --z-project max|mean" if via is None else
               f"choose one in the manifest's column z (0..{n - 1}) or a projection in its column z_project "
               "(max or mean)")
        raise CellwetError(f"{pre}{stack.path}: holds {n} z slices per time point (axes {stack.axes}{plain}); "
                           f"{how}")
    if n == 1 and (z is not None or z_project is not None):
        opt = f"{zo} {z}" if z is not None else f"{po} {z_project}"
        what = ("--z and --z-project choose" if via is None else
                "the manifest's columns z and z_project (leave them empty for this row) choose")
        raise CellwetError(f"{pre}{stack.path}: {opt}: the file holds one plane per time point (axes "
                           f"{stack.axes}); {what} among the z slices of a T x Z x Y x X stack")
    if z is not None and z >= n:
        raise CellwetError(f"{pre}{stack.path}: {zo} {z}: the file holds {n} z slices per time point "
                           f"(0..{n - 1}, axes {stack.axes}{plain})")


def z_frame(stack, t: int, *, z: int | None = None, z_project: str | None = None) -> np.ndarray:
    """The plane of time point ``t`` (:func:`checked_frame`): z slice ``z`` (default 0), or the
    ``z_project`` ("max" or "mean", float32) of all its slices, read one slice at a time."""
    if z_project is None:
        return checked_frame(stack, t, z or 0)
    acc = None
    for k in range(stack.n_slices):
        a = checked_frame(stack, t, k)
        if z_project == "max":
            acc = a if acc is None else np.maximum(acc, a)
        else:
            acc = a.astype(np.float64) if acc is None else acc + a
    return acc if z_project == "max" else (acc / stack.n_slices).astype(np.float32)


def z_info(stack, *, z: int | None, z_project: str | None) -> dict:
    """What run.json records of the z choice."""
    n = stack.n_slices
    plane = ("the only plane" if n == 1 else f"z slice {z} of {n}" if z is not None else
             f"{z_project} projection of {n} z slices" if z_project is not None else "none (not segmented)")
    return dict(z_slices=n, z=z, z_project=z_project, plane=plane)


def open_masks(path: str | Path, *, like: Stack) -> Stack:
    """Open a label image (T x Y x X TIFF, or a folder of per-frame label TIFFs in natural order;
    0 = background, one integer id per object) to track instead of segmenting the stack ``like``.

    Refused in one line naming the file: a shape other than the stack's, z slices, a non-integer
    (float or boolean) image, a pixel size in its metadata that disagrees with the stack's."""
    path = Path(path)
    check_label_file(path, image=like.path)
    ms = open_stack(path, require_pixel=False, sequence_axis="T")
    try:
        check_label_dtype(ms.dtype, path)
        want = (like.n_frames,) + tuple(like.frame_shape)
        got = (ms.n_frames,) + tuple(ms.frame_shape)
        if ms.n_slices > 1 or got != want:
            raise CellwetError(f"{path}: the label image is {' x '.join(map(str, ms.shape))} "
                               f"(axes {ms.axes}); expected the stack's T x Y x X = "
                               f"{' x '.join(map(str, want))} ({like.path})")
        if ms.pixel_size_um is not None and like.pixel_size_um is not None:
            reconcile("pixel size (um)", ms.pixel_size_um, like.pixel_size_um,
                      f"{path} (labels) vs {like.path}")
    except BaseException:
        ms.close()
        raise
    return ms


def mask_frame(masks, t: int) -> np.ndarray:
    """Frame ``t`` of a label image opened by :func:`open_masks`, as uint32 (negative ids and
    ids beyond uint32 refused, naming the file and frame)."""
    a = masks.frame(t)
    check_label_ids(a, f"{masks.path}, frame {t}")
    return a.astype(np.uint32)


def label_stack(frames: list[np.ndarray]) -> np.ndarray:
    """Per-frame label images as one T x Y x X array: uint16 when every id fits, else uint32."""
    top = max((int(f.max()) for f in frames if f.size), default=0)
    dtype = np.uint16 if top <= np.iinfo(np.uint16).max else np.uint32
    return np.stack([np.asarray(f).astype(dtype) for f in frames])


def segment_frame(stack: Stack, t: int, *, settings: TrackSettings, z: int | None = None,
                  z_project: str | None = None) -> np.ndarray:
    """The labels of frame ``t`` (its plane :func:`z_frame`) by ``settings.segmenter``: the
    classical segmentation of ``settings.modality``, or a trained model folder
    (:mod:`cellwet.analysis.trainable`); errors name the file and frame."""
    frame = z_frame(stack, t, z=z, z_project=z_project)
    where = f"{stack.path}, frame {t}"
    try:
        if settings.segmenter == CELLPOSE:
            return cellpose_labels(frame, model_path=settings.cellpose_model, pixel_size_um=stack.pixel_size_um,
                                   cell_diameter_um=settings.cell_diameter_um)
        if settings.segmenter != CLASSICAL:
            return predict_labels(load_model(settings.segmenter), frame, pixel_size_um=stack.pixel_size_um,
                                  what=where)
        return segment(frame, modality=settings.modality, pixel_size_um=stack.pixel_size_um,
                       cell_diameter_um=settings.cell_diameter_um, dic_method=settings.dic_method,
                       shear_angle_deg=settings.shear_angle_deg)
    except CellwetError as e:
        if str(e).startswith(where):
            raise
        raise CellwetError(f"{where}: {e}") from None


def track_file(path: str | Path, *, settings: TrackSettings, pixel_size_um: float | None = None,
               frame_interval_s: float | None = None, channel: int | None = None,
               series: int | None = None, masks: str | Path | None = None,
               labels_out: list | None = None, z: int | None = None,
               z_project: str | None = None, z_via: str | None = None) -> tuple[pd.DataFrame, dict]:
    """Segment every frame of a stack (or take the objects of ``masks``, a label image of the
    stack's shape: see :func:`open_masks`) and link the cells. Returns (tracks, info); the tracks'
    ``label`` is each detection's id in its frame of the label image. The label frames used are
    appended to ``labels_out`` when given. A T x Z x Y x X stack (an ImageJ hyperstack, an
    OME-TIFF, a plain 4D array read as T x Z) is segmented on z slice ``z`` or on the
    ``z_project`` of its slices (:func:`check_z_options`; ``z_via``, its ``via``: where they came
    from, named in the refusals)."""
    with open_stack(path, pixel_size_um=pixel_size_um, frame_interval_s=frame_interval_s,
                    require_time=True, channel=channel, series=series, sequence_axis="TZ") as stack:
        if masks is None:
            check_z_options(stack, z=z, z_project=z_project, via=z_via)
        elif z is not None or z_project is not None:
            if z_via is None:
                raise CellwetError(f"{'--z' if z is not None else '--z-project'}: an option of the segmentation, "
                                   "which --masks replaces")
            raise CellwetError(f"{z_via}: {'z' if z is not None else 'z_project'} given with masks: it chooses "
                               "the plane to segment, and the masks replace the segmentation")
        if stack.n_frames < 2:
            raise CellwetError(f"{path}: a time-lapse needs at least 2 frames, found "
                               f"{stack.n_frames} (axes {stack.axes}, shape {stack.shape})")
        check_scale(stack, cell_diameter_um=settings.cell_diameter_um)
        px = stack.pixel_size_um
        dets = []
        empty_frames = 0
        ms = open_masks(masks, like=stack) if masks is not None else None
        try:
            for t in progress(range(stack.n_frames), total=stack.n_frames,
                              desc=f"{Path(path).name}: frames"):
                if ms is not None:
                    lab = mask_frame(ms, t)
                else:
                    lab = segment_frame(stack, t, settings=settings, z=z, z_project=z_project)
                d = tracking.detect(lab, t)
                empty_frames += d.empty
                dets.append(d)
                if labels_out is not None:
                    labels_out.append(lab)
        finally:
            if ms is not None:
                ms.close()
        info = dict(stack.info(), path=str(path), n_frames=stack.n_frames, pixel_size_um=px,
                    frame_interval_s=stack.frame_interval_s, frame_shape=list(stack.frame_shape),
                    masks=None if masks is None else str(masks),
                    objects="masks" if masks is not None else f"segmented ({settings.modality})",
                    **z_info(stack, z=z, z_project=z_project))
    det = pd.concat(dets, ignore_index=True)
    try:
        tracks = tracking.link(det, search_range_px=settings.max_step_um / px,
                               memory=settings.gap_frames, linker=settings.linker)
    except CellwetError as e:
        raise CellwetError(f"{path}: {e}") from None
    tracks = tracking.add_physical(tracks, pixel_size_um=px, frame_interval_s=info["frame_interval_s"])
    tracks = tracking.label_by_track(tracks)  # label = particle + 1; the detected id is source_label
    info.update(n_detections=len(det), empty_frames=int(empty_frames))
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


TRACK_COLUMNS = ["frame", "x", "y", "particle", "t_s", "x_um", "y_um", "label", "area_px", "source_label"]
# the OME Description of the labels.tif of track and of segment: what their ids are
TRACK_LABELS_DESCRIPTION = "label = particle + 1 of tracks.csv; 0 = background"
SEGMENT_LABELS_DESCRIPTION = "per-frame object ids; not linked"


def track_stack(stack: str, *, out: str, modality: str = "dic", pixel_size_um: float | None = None,
                frame_interval_s: float | None = None, cell_diameter_um: float = 10.0,
                lag_s: float = 45.0, force: bool = False, channel: int | None = None,
                series: int | None = None, masks: str | None = None, linker: str = "trackpy",
                segmenter: str = CLASSICAL, cellpose_model: str | None = None,
                dic_method: str = DEFAULT_DIC_METHOD, shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG,
                z: int | None = None, z_project: str | None = None) -> dict:
    """``cellwet track``: tracks.csv (trackpy columns + physical + ``label``, ``source_label``),
    labels.tif (the objects used, T x Y x X, each with its track's id ``label = particle + 1``; the
    id it was detected with is ``source_label``), tracks.xml (TrackMate), cells.csv, run.json.
    ``masks``: a label image to track instead of segmenting (:func:`open_masks`); ``segmenter``:
    ``classical`` or a model folder of ``cellwet train-segmenter``, or ``cellpose`` with the weights file
    ``cellpose_model``; ``dic_method``, ``shear_angle_deg``: the classical DIC segmentation's
    (:func:`cellwet.analysis.segment.segment`). ``masks`` with another segmenter than the classical
    is refused: the masks replace the segmentation. ``z``, ``z_project``: the plane of a T x Z x Y x X
    stack (:func:`check_z_options`), recorded in run.json's ``input``."""
    if masks is not None and segmenter != CLASSICAL:
        raise CellwetError(f"--segmenter {segmenter}: the segmentation is replaced by --masks; give one of them")
    segmenter, cellpose_model = checked_segmenter(segmenter, cellpose_model)
    settings = TrackSettings(modality=modality, cell_diameter_um=cell_diameter_um, lag_s=lag_s,
                             max_step_um=max(8.0, 0.8 * cell_diameter_um),
                             encounter_distance_um=max(12.0, 1.2 * cell_diameter_um), linker=linker,
                             segmenter=segmenter, cellpose_model=cellpose_model, dic_method=dic_method,
                             shear_angle_deg=shear_angle_deg)
    with OutDir(out, force=force, command="track") as outp:
        frames: list = []
        tracks, info = track_file(stack, settings=settings, pixel_size_um=pixel_size_um,
                                  frame_interval_s=frame_interval_s, channel=channel, series=series,
                                  masks=masks, labels_out=frames, z=z, z_project=z_project)
        seg, cells = filter_and_measure(tracks, settings=settings,
                                        frame_interval_s=info["frame_interval_s"])
        write_csv(outp / "tracks.csv", tracks.reindex(columns=TRACK_COLUMNS))
        for t, f in enumerate(frames):  # one id per track: particle + 1 (new arrays; frames is ours)
            frames[t] = tracking.relabel_by_track(f, tracks, frame=t)
        write_ome_tiff(outp / "labels.tif", label_stack(frames), axes="TYX",
                       pixel_size_um=info["pixel_size_um"], frame_interval_s=info["frame_interval_s"],
                       description=TRACK_LABELS_DESCRIPTION)
        del frames
        write_trackmate_xml(outp / "tracks.xml", tracks, pixel_size_um=info["pixel_size_um"],
                            frame_interval_s=info["frame_interval_s"],
                            frame_shape=tuple(info["frame_shape"]), n_frames=info["n_frames"],
                            image_path=stack, linker=settings.linker, max_step_um=settings.max_step_um,
                            gap_frames=settings.gap_frames)
        write_csv(outp / "cells.csv", cells)
        write_json(outp / "run.json", provenance(command="track", input=info, settings=settings_record(settings),
                                                 **run_record([stack, masks] + _model_inputs(settings))))
    return dict(n_tracks=int(tracks["particle"].nunique()) if len(tracks) else 0,
                n_frames=info["n_frames"], n_cells=len(cells))


OBJECT_COLUMNS = ["frame", "x", "y", "label", "area_px", "x_um", "y_um", "area_um2"]


def checked_segmenter(segmenter: str, cellpose_model: str | None = None) -> tuple[str, str | None]:
    """(segmenter, cellpose weights) checked: ``classical``; ``cellpose`` with an existing weights
    file and the package installed; or a model folder of ``cellwet train-segmenter`` (resolved).
    Refused in one line otherwise."""
    if segmenter == CELLPOSE:
        return segmenter, check_cellpose(cellpose_model)
    if cellpose_model is not None:
        raise CellwetError(f"--cellpose-model: only with --segmenter cellpose, not {segmenter!r}")
    if segmenter == CLASSICAL:
        return segmenter, None
    load_model(segmenter)  # model.json and the forest checked, and together, before any frame is read
    return str(Path(segmenter).resolve()), None


def _model_inputs(settings: TrackSettings) -> list:
    if settings.segmenter == CELLPOSE:
        return [settings.cellpose_model]
    return [] if settings.segmenter == CLASSICAL else [Path(settings.segmenter) / MODEL_FILE]


def _read_annotated(path, *, what: str, labels: bool, pixel_size_um: float,
                    image: str | Path | None = None) -> list[np.ndarray]:
    """The 2D frames of an image or T x Y x X stack (TIFF through :func:`open_stack`, its pixel size
    reconciled with ``pixel_size_um``; PNG and other formats Pillow reads as one frame), checked by
    the validators ``track`` and ``segment`` use: image pixels finite
    (:func:`~cellwet.analysis.io.check_finite_plane`); a label image (``labels``) lossless and not
    the ``image`` itself (:func:`~cellwet.analysis.io.check_label_file`), of integers with ids 0 to
    uint32 (:func:`~cellwet.analysis.io.check_label_dtype`, :func:`~cellwet.analysis.io.check_label_ids`)."""
    p = Path(path)
    if labels:
        check_label_file(p, image=image)
    if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"):
        from PIL import Image

        try:
            with Image.open(p) as im:
                frame = np.array(im)
        except OSError as exc:
            raise CellwetError(f"{p}: cannot read the {what} ({exc})") from None
        if frame.ndim != 2:
            raise CellwetError(f"{p}: a {frame.ndim}-D image (shape {frame.shape}, colour?); expected a 2D "
                               f"single-channel {what}")
        frames = [frame]
    else:
        with open_stack(p, pixel_size_um=pixel_size_um, require_pixel=False, sequence_axis="T") as st:
            if st.n_slices > 1:
                raise CellwetError(f"{p}: holds {st.n_slices} z slices (axes {st.axes}); expected 2D {what} "
                                   "or a T x Y x X stack")
            frames = [st.frame(t) for t in range(st.n_frames)]
    for t, a in enumerate(frames):
        where = f"{p}, frame {t}" if len(frames) > 1 else str(p)
        if labels:
            check_label_dtype(a.dtype, p)
            check_label_ids(a, where)
        else:
            check_finite_plane(a, where)
    return frames


class _Plane:
    """What :func:`check_scale` reads of a stack, for one training frame."""

    def __init__(self, path, shape, pixel_size_um):
        self.path, self.frame_shape, self.pixel_size_um = path, tuple(shape), pixel_size_um
        self.pixel_size_source = "--pixel-size-um"


def train_segmenter(images: list, masks: list, *, pixel_size_um: float, out: str, force: bool = False,
                    seed: int = 0, smooth_px: float | None = None, samples: int | None = None,
                    jobs: int = 1) -> dict:
    """``cellwet train-segmenter``: fit :func:`cellwet.analysis.trainable.train` on images and
    their instance masks (paired in order; a stack pairs frame by frame) and write the model folder
    (model.joblib, model.json with the features, pixel size, training files and sha256, versions).

    Refused in one line naming the file or option, as ``track`` and ``segment`` refuse them (the
    same validators): a pixel size that is not finite and positive, or that disagrees with an
    image's metadata; NaN or infinite pixels; a mask that is lossy (JPEG), not of integers, with
    negative ids, the image itself, or of another shape; masks without objects, with a median cell
    under 3 px or larger than the frame, or (at this pixel size) outside 1-1000 um; masks without
    background, interior or boundary pixels; a seed that is not an integer >= 0; a ``samples``
    under 3 or ``jobs`` under 1.

    ``samples`` (``--samples``): the total number of training pixels, split evenly across the three
    classes and the frames (:func:`cellwet.analysis.trainable.sample_plan`; default
    :data:`cellwet.analysis.trainable.DEFAULT_SAMPLES`); ``jobs`` (``--jobs``): threads for the
    features and the forest (the model does not depend on it). Returns ``n_images``, ``n_objects``
    and ``n_pixels`` (the pixels sampled)."""
    check_positive_option(pixel_size_um, "--pixel-size-um")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CellwetError(f"--seed: expected an integer >= 0, got {seed!r}")
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, (int, np.integer))
                                or samples < len(trainable.CLASSES)):
        raise CellwetError(f"--samples: expected an integer >= {len(trainable.CLASSES)} (one pixel per class "
                           f"at least), got {samples!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise CellwetError(f"--jobs: expected an integer >= 1, got {jobs!r}")
    if smooth_px is not None and (isinstance(smooth_px, bool) or not isinstance(smooth_px, (int, float))
                                  or not math.isfinite(smooth_px) or smooth_px < 0):
        raise CellwetError(f"--smooth-px: expected a finite number >= 0, got {smooth_px!r}")
    if len(images) != len(masks):
        raise CellwetError(f"train-segmenter: {len(images)} --images but {len(masks)} --masks; expected "
                           "one mask file per image file, in the same order")
    imgs, labs, sources = [], [], []
    for ip, mp in zip(images, masks):
        fi = _read_annotated(ip, what="images", labels=False, pixel_size_um=pixel_size_um)
        fm = _read_annotated(mp, what="masks", labels=True, pixel_size_um=pixel_size_um, image=ip)
        if len(fi) != len(fm) or any(a.shape != b.shape for a, b in zip(fi, fm)):
            raise CellwetError(f"{mp}: {len(fm)} frame(s) of {fm[0].shape}; expected the image's {len(fi)} "
                               f"frame(s) of {fi[0].shape} ({ip})")
        if any(np.array_equal(a, b) for a, b in zip(fi, fm)):
            raise CellwetError(f"{mp}: holds the same pixels as the image {ip}; expected its instance mask "
                               "(0 = background, one id per cell)")
        imgs += fi
        labs += fm
        sources += [str(mp)] * len(fm)
    areas = [np.bincount(m.ravel().astype(np.int64))[1:] for m in labs]
    areas = np.concatenate([a[a > 0] for a in areas])
    if not areas.size:
        raise CellwetError(f"{', '.join(map(str, masks))}: the masks hold no objects (expected labelled cells, "
                           "0 = background)")
    d_px = 2 * np.sqrt(float(np.median(areas)) / np.pi)
    d_um = d_px * pixel_size_um
    for ip, a in zip(images, imgs):
        check_scale(_Plane(ip, a.shape, pixel_size_um), cell_diameter_um=d_um,
                    diameter_from=f"the masks ({', '.join(map(str, masks))}: their median cell spans {d_px:.3g} px)")
    lo, hi = TRAINING_CELL_UM
    if not lo <= d_um <= hi:
        raise CellwetError(f"--pixel-size-um {pixel_size_um:g}: the masks' median cell spans {d_px:.3g} px, "
                           f"{d_um:.3g} um at this pixel size; expected cells of {lo:g} to {hi:g} um: check the "
                           "pixel size (in um)")
    with OutDir(out, force=force, command="train-segmenter") as outp:
        forest, meta = trainable.train(imgs, labs, pixel_size_um=pixel_size_um, rng=np.random.default_rng(seed),
                                       sources=sources, samples=samples, jobs=int(jobs),
                                       **({} if smooth_px is None else dict(smooth_px=smooth_px)))
        meta.update(seed=int(seed), training=[dict(image=str(Path(i).resolve()), image_sha256=sha256_file(i),
                                                   masks=str(Path(m).resolve()), masks_sha256=sha256_file(m))
                                              for i, m in zip(images, masks)],
                    versions=trainable.versions())
        trainable.save_model(outp, forest, meta)
    n_obj = sum(int(len(np.unique(m)) - (m.min() == 0)) for m in labs)
    return dict(n_images=len(imgs), n_objects=n_obj, n_pixels=meta["n_training_pixels"])


def segment_stack(stack: str, *, out: str, modality: str = "dic", pixel_size_um: float | None = None,
                  cell_diameter_um: float = 10.0, force: bool = False, channel: int | None = None,
                  series: int | None = None, segmenter: str = CLASSICAL,
                  cellpose_model: str | None = None, dic_method: str = DEFAULT_DIC_METHOD,
                  shear_angle_deg: float = DEFAULT_SHEAR_ANGLE_DEG, z: int | None = None,
                  z_project: str | None = None) -> dict:
    """``cellwet segment``: labels.tif (T x Y x X; a 2D image is one frame), objects.csv (one row
    per object: centroid in px and um, label, area), run.json. ``segmenter``: the classical
    segmentation of ``modality`` or a model folder of ``cellwet train-segmenter``. The labels.tif
    is what ``cellwet track --masks`` reads. ``z``, ``z_project``: the plane of each time point of
    a stack with z slices (:func:`check_z_options`), recorded in run.json's ``input``."""
    segmenter, cellpose_model = checked_segmenter(segmenter, cellpose_model)
    settings = TrackSettings(modality=modality, cell_diameter_um=cell_diameter_um, segmenter=segmenter,
                             cellpose_model=cellpose_model, dic_method=dic_method,
                             shear_angle_deg=shear_angle_deg)
    with OutDir(out, force=force, command="segment") as outp:
        with open_stack(stack, pixel_size_um=pixel_size_um, channel=channel, series=series,
                        sequence_axis="TZ") as st:
            check_z_options(st, z=z, z_project=z_project)
            check_scale(st, cell_diameter_um=cell_diameter_um)
            frames = [segment_frame(st, t, settings=settings, z=z, z_project=z_project)
                      for t in progress(range(st.n_frames), total=st.n_frames, desc="segment: frames")]
            info = dict(st.info(), path=str(stack), frame_shape=list(st.frame_shape),
                        **z_info(st, z=z, z_project=z_project))
        px = info["pixel_size_um"]
        det = pd.concat([tracking.detect(f, t) for t, f in enumerate(frames)], ignore_index=True)
        det = det.assign(x_um=det["x"] * px, y_um=det["y"] * px, area_um2=det["area_px"] * px ** 2)
        write_ome_tiff(outp / "labels.tif", label_stack(frames), axes="TYX", pixel_size_um=px,
                       frame_interval_s=info["frame_interval_s"], description=SEGMENT_LABELS_DESCRIPTION)
        write_csv(outp / "objects.csv", det[OBJECT_COLUMNS])
        write_json(outp / "run.json", provenance(command="segment", input=info, n_objects=len(det),
                                                 settings=dict(modality=modality,
                                                               cell_diameter_um=cell_diameter_um,
                                                               segmenter=segmenter,
                                                               cellpose_model=cellpose_model,
                                                               dic_method=dic_method,
                                                               shear_angle_deg=shear_angle_deg),
                                                 **run_record([stack] + _model_inputs(settings))))
    return dict(n_objects=len(det), n_frames=len(frames))


def contact_table(top_path, bottom_path, *, pixel_size_um: float | None = None,
                  cell_diameter_um: float = 10.0, outlines_out: list | None = None,
                  channel: int | None = None, channel_bottom: int | None = None,
                  footprint_edge: str = contact_mod.DEFAULT_FOOTPRINT_EDGE) -> pd.DataFrame:
    """Matched contact areas for one top/bottom pair of files (2D images or T x Y x X); the
    outlines of the matched cells are appended to ``outlines_out`` when given. ``channel``
    (and ``channel_bottom``, default the same) choose a channel of multi-channel files."""
    cb = channel if channel_bottom is None else channel_bottom
    with open_stack(top_path, pixel_size_um=pixel_size_um, channel=channel) as st, \
            open_stack(bottom_path, pixel_size_um=pixel_size_um, channel=cb) as sb:
        for s_ in (st, sb):
            if s_.n_slices > 1:
                raise CellwetError(f"{s_.path}: holds {s_.n_slices} z slices (axes {s_.axes}); a "
                                   "contact image is one confocal slice per time point")
        px = reconcile("pixel size (um)", st.pixel_size_um, sb.pixel_size_um,
                       f"{top_path} vs {bottom_path}")
        if st.n_frames != sb.n_frames or st.frame_shape != sb.frame_shape:
            raise CellwetError(f"{top_path} and {bottom_path}: top and bottom must have the same frames "
                               f"and size ({st.n_frames}x{st.frame_shape} vs {sb.n_frames}x{sb.frame_shape})")
        check_scale(st, cell_diameter_um=cell_diameter_um)
        rows, lines = [], []
        for t in range(st.n_frames):
            top, bot = checked_frame(st, t), checked_frame(sb, t)
            try:
                df, ol = contact_mod.contact_areas(top, bot, pixel_size_um=px,
                                                   cell_diameter_um=cell_diameter_um, with_outlines=True,
                                                   footprint_edge=footprint_edge)
            except CellwetError as e:
                raise CellwetError(f"{top_path} / {bottom_path}, time point {t}: {e}") from None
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
    num = [c for c in ("x_um", "y_um", "area_top_um2", "area_bottom_um2", "area_ratio_bottom_over_top",
                       "area_ratio_top_over_bottom") if c in pairs]
    pairs = pairs.astype({c: float for c in num})  # a copy; an all-empty time point leaves object columns
    pairs = pairs[pairs["time_point"] < pairs["time_point"].min() + n_time_points]
    first_t = pairs["time_point"].min()
    base = pairs[pairs["time_point"] == first_t].reset_index(drop=True)
    assigned = []
    for t, g in pairs.groupby("time_point"):
        for i, r in g.iterrows():
            d = np.hypot(base.x_um.to_numpy() - r.x_um, base.y_um.to_numpy() - r.y_um)
            d = pd.Series(d, index=base.index)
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
                 force: bool = False, channel: int | None = None,
                 footprint_edge: str = contact_mod.DEFAULT_FOOTPRINT_EDGE) -> dict:
    """``cellwet contact``: contact.csv (per time point) and cells.csv (averaged per cell);
    ``footprint_edge``: :func:`cellwet.analysis.contact.contact_labels`."""
    contact_mod.check_footprint_edge(footprint_edge, name="--footprint-edge")
    with OutDir(out, force=force, command="contact") as outp:
        lines: list = []
        pairs = contact_table(top, bottom, pixel_size_um=pixel_size_um, outlines_out=lines,
                              channel=channel, footprint_edge=footprint_edge)
        cells = average_over_time_points(pairs)
        write_csv(outp / "contact.csv", pairs)
        write_csv(outp / "outlines.csv", pd.concat(lines, ignore_index=True))
        write_csv(outp / "cells.csv", cells)
        write_json(outp / "run.json", provenance(command="contact", top=str(top), bottom=str(bottom),
                                                 footprint_edge=footprint_edge))
    return dict(n_cells=len(cells))


# ---------------------------------------------------------------------------------------------

def _tracked_column(m: pd.DataFrame, col: str, path, resolve, *, only: str) -> None:
    """Replace manifest column ``col`` (if absent, all empty) by None on blank rows and
    ``resolve(value, row)`` elsewhere; a value on a row of a kind that is not tracked is refused
    (``only`` says where it belongs)."""
    out = []
    for i, v in enumerate(m[col] if col in m else [None] * len(m)):
        if is_blank(v):
            out.append(None)
            continue
        if m["kind"].iloc[i] not in TRACKED_KINDS:
            raise CellwetError(f"manifest {path}, row {i + 2}: {col} given for a {m['kind'].iloc[i]} "
                               f"row; {only}")
        out.append(resolve(str(v).strip(), i))
    m[col] = pd.Series(out, index=m.index, dtype=object)

def file_fingerprint(path: str | Path, chunk: int = 1 << 20) -> tuple:
    """(size, sha256 of the first and last MiB): equal for copies of one file."""
    import hashlib

    p = Path(path)
    if p.is_dir():
        return ("dir",) + tuple(sorted((f.name, file_fingerprint(f, chunk)) for f in p.iterdir()
                                       if f.suffix.lower() in (".tif", ".tiff")))
    size = p.stat().st_size
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        h.update(fh.read(chunk))
        if size > chunk:
            fh.seek(max(chunk, size - chunk))
            h.update(fh.read(chunk))
    return (size, h.hexdigest())


def read_manifest(path: str | Path) -> pd.DataFrame:
    """Read and check a manifest; paths resolve against the manifest's folder.

    Refused with the row named: an empty ``path``, ``kind``, ``day`` or ``bottom_coating``; a
    chamber height that is not a finite positive number; a chamber length, pixel size or frame
    interval given but not finite and positive; an image file listed twice (by path, or two copies
    of the same data), which would count its cells twice; on the optional columns, a ``channel`` or
    ``series`` that is not an integer >= 0, a ``masks`` file or ``segmenter`` folder not found, a
    ``z`` that is not an integer >= 0 or a ``z_project`` other than max or mean (the plane of a
    T x Z x Y x X stack, as ``track --z`` / ``--z-project``), both on one row, either with
    ``masks``, or any of these four on a row that is not tracked."""
    path = Path(path)
    m = read_table(path, what="manifest", required=MANIFEST_COLUMNS)
    if m.empty:
        raise CellwetError(f"manifest {path}: holds no rows (expected one row per image file)")
    m = m.copy()
    for col in ("path", "kind", "day", "bottom_coating"):
        blank = [i for i, v in enumerate(m[col]) if is_blank(v)]
        if blank:
            raise CellwetError(f"manifest {path}, row {blank[0] + 2}: {col} is empty")
    m["path"] = m["path"].astype(str).str.strip()
    m["kind"] = m["kind"].astype(str).str.strip().str.lower()
    m["bottom_coating"] = m["bottom_coating"].astype(str).str.strip()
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
        bad_val = vals.notna() & ~(np.isfinite(vals) & (vals > 0))
        if col == "chamber_height_um":
            bad_val |= vals.isna()
        if bad_val.any():
            i = int(np.flatnonzero(bad_val)[0])
            raw = m[col].iloc[i]
            shown = raw if isinstance(raw, str) else ("empty" if pd.isna(raw) else f"{float(raw):g}")
            raise CellwetError(f"manifest {path}, row {i + 2}: {col} = {shown}; expected a "
                               f"finite positive number{'' if col == 'chamber_height_um' else ' (or empty)'}")
        m[col] = vals
    m["path"] = [str((path.parent / p).resolve()) if not Path(p).is_absolute() else p for p in m["path"]]
    for i, p in enumerate(m["path"]):
        if not Path(p).exists():
            raise CellwetError(f"manifest {path}, row {i + 2}: image file {p} not found")
    seen: dict = {}
    for i, p in enumerate(m["path"]):
        try:
            key = file_fingerprint(p)
        except OSError as exc:
            raise CellwetError(f"manifest {path}, row {i + 2}: cannot read {p} ({exc.strerror})") from None
        if key in seen:
            j = seen[key]
            same = "the same file" if Path(p) == Path(m["path"].iloc[j]) else "copies of the same data"
            raise CellwetError(f"manifest {path}, rows {j + 2} and {i + 2}: {same} "
                               f"({Path(m['path'].iloc[j]).name}, {Path(p).name}); each image must be "
                               "listed once (its cells would be counted twice)")
        seen[key] = i
    for col in ("channel", "series"):  # optional: which channel / series of the file to read
        if col not in m:
            m[col] = None
            continue
        vals = []
        for i, v in enumerate(m[col]):
            if is_blank(v):
                vals.append(None)
                continue
            try:
                f = float(v)
                ok = f.is_integer() and f >= 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise CellwetError(f"manifest {path}, row {i + 2}: {col} = {v!r}; expected an "
                                   "integer >= 0 (or empty)")
            vals.append(int(f))
        m[col] = pd.Series(vals, index=m.index, dtype=object)
    # optional, on tracked rows only: a label image tracked instead of segmenting, and the row's
    # segmenter ('classical' or a trained model folder)
    def masks_file(v: str, i: int) -> str:
        mp = Path(v)
        mp = mp if mp.is_absolute() else (path.parent / mp).resolve()
        if not mp.exists():
            raise CellwetError(f"manifest {path}, row {i + 2}: masks file {mp} not found")
        return str(mp)

    def segmenter_folder(v: str, i: int) -> str:
        if v == CLASSICAL:
            return v
        sp = Path(v) if Path(v).is_absolute() else (path.parent / v).resolve()
        if not sp.is_dir():
            raise CellwetError(f"manifest {path}, row {i + 2}: segmenter {v!r}: no such model folder "
                               f"({sp}); expected 'classical' or a folder of cellwet train-segmenter")
        return str(sp)

    kinds = "/".join(TRACKED_KINDS)
    _tracked_column(m, "masks", path, masks_file,
                    only=f"expected masks only on {kinds} rows (the stacks that are tracked)")
    _tracked_column(m, "segmenter", path, segmenter_folder, only=f"expected it only on {kinds} rows")

    # optional, on tracked rows only: the plane of a T x Z x Y x X stack (track's --z, --z-project)
    def z_slice(v: str, i: int) -> int:
        try:
            f = float(v)
            ok = f.is_integer() and f >= 0
        except ValueError:
            ok = False
        if not ok:
            raise CellwetError(f"manifest {path}, row {i + 2}: z = {v!r}; expected an integer >= 0 (the z slice "
                               "to segment, from 0) or empty")
        return int(f)

    def z_projection(v: str, i: int) -> str:
        if v.lower() not in Z_PROJECTIONS:
            raise CellwetError(f"manifest {path}, row {i + 2}: z_project = {v!r}; expected "
                               f"{' or '.join(Z_PROJECTIONS)} (the projection of the z slices to segment) or empty")
        return v.lower()

    _tracked_column(m, "z", path, z_slice, only=f"expected it only on {kinds} rows (the stacks that are "
                    "segmented)")
    _tracked_column(m, "z_project", path, z_projection, only=f"expected it only on {kinds} rows (the stacks "
                    "that are segmented)")
    for i, (z, zp, mk) in enumerate(zip(m["z"], m["z_project"], m["masks"])):
        if z is not None and zp is not None:
            raise CellwetError(f"manifest {path}, row {i + 2}: z = {z} and z_project = {zp}: give one of them "
                               "(a slice or a projection)")
        if mk is not None and (z is not None or zp is not None):
            raise CellwetError(f"manifest {path}, row {i + 2}: {'z' if z is not None else 'z_project'} given "
                               "with masks: it chooses the plane to segment, and the masks replace the "
                               "segmentation")
    if "chamber_x0_um" not in m:
        m["chamber_x0_um"] = 0.0
    x0 = pd.to_numeric(m["chamber_x0_um"], errors="coerce")
    bad_x0 = (m["chamber_x0_um"].notna() & x0.isna()) | (x0.notna() & ~np.isfinite(x0))
    if bad_x0.any():
        i = int(np.flatnonzero(bad_x0)[0])
        raise CellwetError(f"manifest {path}, row {i + 2}: chamber_x0_um = {m['chamber_x0_um'].iloc[i]!s}; "
                           "expected a finite number (or empty)")
    m["chamber_x0_um"] = x0
    if "sample" not in m:
        m["sample"] = ""
    m["sample"] = pd.Series(["" if is_blank(v) else str(v) for v in m["sample"]], index=m.index, dtype=object)
    return m


def load_json(path) -> dict:
    return json.loads(Path(path).read_text())
