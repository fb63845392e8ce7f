"""TIFF, OME-TIFF, ImageJ hyperstacks, MetaMorph STK/MetaSeries and Zeiss LSM, through tifffile.

The axes and shape of an image are those of tifffile's ``TiffFile(...).series[i]`` (for an OME-TIFF
tifffile reads them from the OME ``DimensionOrder`` and sizes, so every order the schema allows is
read); the physical metadata come from the file's own metadata: OME through ``ome-types``
(:mod:`cellwet.analysis.readers.ome`), ImageJ calibration, MetaMorph calibration, LSM voxel sizes.
Planes are read lazily, one at a time: by a positioned read of one plane where the data are
contiguous and uncompressed (a stack larger than memory is processed with a peak of a few frames),
else by decoding the page that holds it through one open file (``imagecodecs`` decodes LZW, zlib,
zstd, JPEG, ...).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import (Stack, check_square, corrupt_in_log, exc_line, positive,
                                           tifffile_log)
from cellwet.analysis.readers.ome import ome_physical
from cellwet.outputs import atomic_write_bytes

# what a plain 4D array's notes say when it is read as T x Z x Y x X (open_stack(sequence_axis="TZ"))
PLAIN_4D_NOTE = "a plain 4D array whose axes the file does not name: read as T x Z x Y x X (time, then z)"

# free-text units of ImageJ and MetaMorph calibrations (OME units go through ome-types)
_UNIT_TO_UM = {"um": 1.0, "µm": 1.0, "μm": 1.0, "micron": 1.0, "microns": 1.0, "\\u00b5m": 1.0,
               "micrometer": 1.0, "nm": 1e-3, "nanometer": 1e-3, "pm": 1e-6, "å": 1e-4, "a": 1e-4,
               "mm": 1e3, "millimeter": 1e3, "cm": 1e4, "centimeter": 1e4, "m": 1e6, "meter": 1e6,
               "inch": 25.4e3, "in": 25.4e3}
_UNCALIBRATED = {"pixel", "pixels", "px", "", "none"}
_TIME_TO_S = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3, "msec": 1e-3,
              "µs": 1e-6, "us": 1e-6, "ns": 1e-9, "min": 60.0, "minute": 60.0, "minutes": 60.0,
              "h": 3600.0, "hr": 3600.0, "hour": 3600.0, "hours": 3600.0}


def unit_um(unit, source: str, what: str) -> float | None:
    """um per ``unit`` (a calibration's free-text unit); None for an uncalibrated unit (pixel); an
    unknown unit is refused naming ``source`` and ``what``."""
    u = str(unit).strip()
    if u.lower() in _UNCALIBRATED:
        return None
    for cand in (u, u.lower(), u.replace("\\u00B5", "µ"), u.lower().replace("\\u00b5", "µ")):
        if cand in _UNIT_TO_UM:
            return _UNIT_TO_UM[cand]
    raise CellwetError(f"{source}: {what} unit {u!r} is not a length unit cellwet knows "
                       f"(um, nm, mm, cm, m, inch); pass --pixel-size-um")


def time_s(unit, source: str) -> float:
    """Seconds per ``unit`` (a free-text time unit); an unknown unit is refused naming ``source``."""
    u = str(unit).strip()
    for cand in (u, u.lower()):
        if cand in _TIME_TO_S:
            return _TIME_TO_S[cand]
    raise CellwetError(f"{source}: time unit {u!r} is not one cellwet knows (s, ms, min, h); "
                       "pass --frame-interval-s")


class TiffPlanes:
    """Reads planes of one series through one open ``TiffFile`` (compressed pages), or by
    positioned reads in the file's byte order (contiguous uncompressed data).

    ``index_of`` maps each position of the file's axes to its role ("t", "z", "c" or None), so the
    planes are found whatever order the file stores its axes in."""

    def __init__(self, path: Path, tf, series_index: int, file_axes: str, file_shape: tuple, *,
                 index_of: dict, channel: int, byteorder: str, dataoffset: int | None, dtype: np.dtype):
        self.path, self.tf, self.series_index = path, tf, series_index
        self.file_axes, self.file_shape = file_axes, tuple(file_shape)
        self.index_of = index_of
        self.channel = channel
        self.dtype = np.dtype(dtype).newbyteorder(byteorder)
        self.dataoffset = dataoffset
        self.iy = file_axes.index("Y")
        if dataoffset is None:
            pages = tf.series[series_index].pages
            first = pages[0]
            self.page_ndim = len(first.shape)
            self.pages = pages
            if tuple(file_shape[-self.page_ndim:]) != tuple(first.shape):
                raise CellwetError(f"{path}: unsupported page layout (series {tuple(file_shape)}, "
                                   f"pages {tuple(first.shape)})")

    def _lead_index(self, n_lead: int, t: int, z: int) -> int:
        idx = []
        for pos in range(n_lead):
            role = self.index_of.get(pos)
            idx.append({"t": t, "z": z, "c": self.channel}.get(role, 0))
        return int(np.ravel_multi_index(idx, self.file_shape[:n_lead])) if n_lead else 0

    def plane(self, t: int, z: int) -> np.ndarray:
        """The plane of frame ``t``, z slice ``z`` and the chosen channel."""
        if self.dataoffset is not None:
            lead = self.iy
            block_shape = self.file_shape[lead:]
            n = int(np.prod(block_shape))
            i = self._lead_index(lead, t, z)
            with open(self.path, "rb") as fh:
                fh.seek(self.dataoffset + i * n * self.dtype.itemsize)
                a = np.fromfile(fh, dtype=self.dtype, count=n)
            if a.size != n:
                raise CellwetError(f"{self.path}: file is truncated (frame {t}, z {z})")
            a = a.reshape(block_shape)
        else:
            lead = len(self.file_shape) - self.page_ndim
            i = self._lead_index(lead, t, z)
            if i >= len(self.pages) or self.pages[i] is None:
                raise CellwetError(f"{self.path}: file is truncated (frame {t}, z {z}: page {i} of "
                                   f"{len(self.pages)})")
            try:
                a = self.pages[i].asarray()
            except Exception as exc:
                raise CellwetError(f"{self.path}, frame {t}: cannot decode the page "
                                   f"({exc_line(exc)}); the file is truncated or corrupt") from None
        # axes stored inside the block read (planar samples, interleaved samples): pick by role
        for pos in range(len(self.file_shape) - 1, lead - 1, -1):
            if self.file_axes[pos] in "YX":
                continue
            role = self.index_of.get(pos)
            a = np.take(a, {"t": t, "z": z, "c": self.channel}.get(role, 0), axis=pos - lead)
        if a.ndim != 2:
            raise CellwetError(f"{self.path}: unsupported plane shape {a.shape}")
        return a

    def close(self) -> None:
        """Close the open ``TiffFile``."""
        if self.tf is not None:
            self.tf.close()
            self.tf = None


# ------------------------------------------------------------------------------- metadata
def _resolution_um(page, unit_factor: float) -> tuple[float | None, float | None]:
    out = []
    for tag in ("XResolution", "YResolution"):
        t = page.tags.get(tag)
        if t is None:
            out.append(None)
            continue
        num, den = t.value
        out.append(den / num * unit_factor if num and den else None)
    return out[0], out[1]


def _imagej_metadata(tf, source: str) -> dict:
    md = tf.imagej_metadata or {}
    out: dict = {}
    if positive(md.get("finterval")) is not None:
        out["frame_interval_s"] = float(md["finterval"]) * time_s(md.get("tunit", "s"), source)
        out["frame_interval_source"] = "ImageJ finterval"
    unit = md.get("unit")
    f = None if unit is None else unit_um(unit, source, "ImageJ calibration")
    if f is not None:
        if positive(md.get("spacing")) is not None:
            out["z_step_um"] = float(md["spacing"]) * f
        x, y = _resolution_um(tf.pages[0], f)
        if x is not None:
            out["pixel_size_um"], out["pixel_size_source"] = x, f"ImageJ calibration (unit {unit})"
            if y is not None:
                out["pixel_size_y_um"] = y
    return out


def _calibration(x, y, unit, source: str, what: str, label: str) -> dict:
    """pixel_size_um (and _y_um) from a calibration in ``unit`` (``what`` names it in a refusal)."""
    x, y = positive(x), positive(y)
    f = unit_um(unit, source, what) if x is not None else None
    if f is None:
        return {}
    out = {"pixel_size_um": x * f, "pixel_size_source": label}
    if y is not None:
        out["pixel_size_y_um"] = y * f
    return out


def _metamorph_metadata(tf, source: str) -> dict:
    if tf.is_stk:
        md = tf.stk_metadata or {}
        return _calibration(md.get("XCalibration"), md.get("YCalibration"), md.get("CalibrationUnits", "um"),
                            source, "MetaMorph calibration", "MetaMorph STK calibration")
    if tf.is_metaseries:
        md = (tf.metaseries_metadata or {}).get("PlaneInfo", {})
        return _calibration(md.get("spatial-calibration-x"), md.get("spatial-calibration-y"),
                            md.get("spatial-calibration-units", "um"), source, "MetaSeries calibration",
                            "MetaSeries spatial-calibration-x")
    return {}


def _lsm_metadata(tf) -> dict:
    md = tf.lsm_metadata or {}
    out: dict = {}
    x, y = positive(md.get("VoxelSizeX")), positive(md.get("VoxelSizeY"))
    if x is not None:  # metres
        out["pixel_size_um"], out["pixel_size_source"] = x * 1e6, "Zeiss LSM VoxelSizeX"
        if y is not None:
            out["pixel_size_y_um"] = y * 1e6
    z = positive(md.get("VoxelSizeZ"))
    if z is not None:
        out["z_step_um"] = z * 1e6
    t = positive(md.get("TimeIntervall"))
    if t is not None and md.get("DimensionTime", 1) > 1:
        out["frame_interval_s"], out["frame_interval_source"] = t, "Zeiss LSM TimeIntervall"
    return out


def file_meta(tf, series_index: int, source: str) -> dict:
    """The physical metadata of series ``series_index`` of an open ``TiffFile``: from its OME-XML,
    else LSM, ImageJ, MetaMorph metadata, else cellwet's own description (``pixel_size_um``).

    Returns
    -------
    dict
        Any of ``pixel_size_um``, ``pixel_size_source``, ``pixel_size_y_um``, ``z_step_um``,
        ``frame_interval_s``, ``frame_interval_source``, and ``problem`` (unusable OME-XML).
    """
    problem = None
    if tf.is_ome and tf.ome_metadata:
        m = ome_physical(tf.ome_metadata, series=series_index, source=source)
        problem = m.pop("problem", None)
        if m:
            return m
    if tf.is_lsm:
        m = _lsm_metadata(tf)
        if m:
            return m
    if tf.is_imagej:
        m = _imagej_metadata(tf, source)
        if m:
            return m
    if tf.is_stk or tf.is_metaseries:
        m = _metamorph_metadata(tf, source)
        if m:
            return m
    out: dict = {}
    desc = tf.pages[0].description or ""
    m = re.search(r'"pixel_size_um":\s*([0-9.eE+-]+)', desc)
    if m and positive(m.group(1)) is not None:
        out["pixel_size_um"], out["pixel_size_source"] = float(m.group(1)), "TIFF description"
    if problem:
        out["problem"] = problem
    return out


# ------------------------------------------------------------------------------- opening
def check_page_bounds(path: Path, tf, pages) -> None:
    """Refuse a file whose pages' data end past the end of the file (truncated), naming it."""
    own = os.path.getsize(path)
    for i, p in enumerate(pages):
        if p is None:
            raise CellwetError(f"{path}: file is truncated (page {i} is missing)")
        try:  # a multi-file OME series: each page against its own file
            size = int(p.parent.filehandle.size)
        except (AttributeError, TypeError, ValueError):
            size = own
        for off, cnt in zip(p.dataoffsets, p.databytecounts):
            if off + cnt > size:
                raise CellwetError(f"{path}: file is truncated (the data of page {i} end at byte "
                                   f"{off + cnt}, the file has {size})")


def _real_series(tf) -> list[int]:
    """Series that are images of their own (not reduced-resolution thumbnails)."""
    out = []
    for i, s in enumerate(tf.series):
        try:
            reduced = bool(getattr(s.keyframe, "subfiletype", 0) & 1)
        except Exception:
            reduced = False
        if not reduced or i == 0:
            out.append(i)
    return out


def open_tiff(path: Path, *, channel: int | None, series: int | None, sequence_axis: str) -> Stack:
    """Open a TIFF lazily and settle its axes, channel and series (the physical metadata as the
    file states them; :func:`cellwet.analysis.io.open_stack` reconciles them with given values).

    Parameters
    ----------
    path : Path
        The file.
    channel, series : int or None
        The channel and series to read (refused when needed and absent, or out of range).
    sequence_axis : {"T", "Z", "TZ"}
        What an axis the file does not name means (:func:`cellwet.analysis.io.open_stack`).

    Returns
    -------
    Stack
        The stack, its axes in the order T, Z, Y, X whatever order the file stores them in.
    """
    import tifffile

    with tifffile_log() as log:
        try:
            tf = tifffile.TiffFile(path)
        except Exception as exc:
            raise CellwetError(f"{path}: cannot read as TIFF ({exc_line(exc)})") from None
        try:
            stack = _build_tiff_stack(path, tf, log, channel=channel, series=series,
                                      sequence_axis=sequence_axis)
        except CellwetError:
            tf.close()
            raise
        except Exception as exc:
            tf.close()
            if log:
                raise CellwetError(f"{path}: file is truncated or corrupt (tifffile: {log[0]})") from None
            raise CellwetError(f"{path}: cannot read as TIFF ({exc_line(exc)})") from None
    return stack


def _check_truncation(path: Path, tf, s, si: int, log, axes: str, shape: tuple) -> None:
    """Truncation and corruption, before anything the file says is believed."""
    size = os.path.getsize(path)
    offset = s.dataoffset
    if offset is not None and offset + s.nbytes > size:
        raise CellwetError(f"{path}: file is truncated (the data need {offset + s.nbytes} bytes, "
                           f"the file has {size})")
    if offset is None:
        check_page_bounds(path, tf, list(s.pages))
    n_planes = int(np.prod([n for a, n in zip(axes, shape) if a not in "YXS"] or [1]))
    if tf.is_imagej:
        images = (tf.imagej_metadata or {}).get("images")
        if isinstance(images, int) and images > n_planes:
            raise CellwetError(f"{path}: file is truncated (ImageJ metadata: {images} images, "
                               f"found {n_planes})")
    if tf.is_shaped and not tf.is_imagej and not tf.is_ome:
        md = tf.shaped_metadata or ()
        shp = md[si].get("shape") if si < len(md) and isinstance(md[si], dict) else None
        if shp and int(np.prod(shp)) != int(np.prod(shape)):
            raise CellwetError(f"{path}: file is truncated (its description says shape "
                               f"{tuple(shp)}, found {shape})")
    if corrupt_in_log(log):
        raise CellwetError(f"{path}: file is truncated or corrupt (tifffile: {log[0]})")


def _map_axes(path: Path, tf, axes: str, shape: tuple, sequence_axis: str) -> tuple[list[str], list[str]]:
    """What each of the series' axes means: T, Z, C (channels), c (colour samples), Y, X or _
    (length 1, ignored); with the notes saying what was decided."""
    interleaved = axes.endswith("S")
    notes: list[str] = []
    mapped = list(axes)
    for i, a in enumerate(axes):
        if a == "S":
            planar_default = (not interleaved and tf.is_shaped and not tf.is_imagej and not tf.is_ome)
            if planar_default:
                mapped[i] = "Q"  # tifffile's default for a plain (3|4, Y, X) array: not colour
                notes.append(f"the {shape[i]} planes stored as RGB planes by tifffile's default "
                             f"are read as {sequence_axis[0]} (a plain stack, not colour)")
            else:
                mapped[i] = "c"  # colour samples
        elif a in "IQ":
            mapped[i] = "Q"
    if tf.is_imagej and "C" in mapped and "T" not in mapped and "Z" not in mapped:
        ij = tf.imagej_metadata or {}
        mode = str(ij.get("mode", "")).lower()
        # only tifffile's own ImageJ writer (signature 1.11a) calls any 3D stack 'channels'; a file
        # that ImageJ/Fiji wrote with channels has channels, shown in grayscale or not
        if mode not in ("composite", "color", "colour") and str(ij.get("ImageJ", "")) == "1.11a":
            ci = mapped.index("C")
            mapped[ci] = "Q"  # tifffile writes any 3D ImageJ stack as 'channels'
            notes.append(f"ImageJ 'channels' without frames, slices or a composite mode read as "
                         f"{sequence_axis[0]}")
    unknown = [i for i, a in enumerate(mapped) if a == "Q" and shape[i] > 1]
    if len(unknown) == 2 and sequence_axis == "TZ" and not any(a in mapped for a in "TZCc"):
        # a plain T x Z x Y x X array, read so because the caller chooses a z plane or projection
        mapped[unknown[0]], mapped[unknown[1]] = "T", "Z"
        notes.append(PLAIN_4D_NOTE)
        unknown = []
    if len(unknown) > 1:
        raise CellwetError(f"{path}: a {len(shape)}D array of shape {shape} whose axes the file does "
                           "not name; cellwet cannot tell time from z or channels: save it as an "
                           "ImageJ hyperstack or OME-TIFF with axes")
    for i in unknown:
        if sequence_axis[0] in mapped:
            raise CellwetError(f"{path}: axes {axes}: an unnamed axis of length {shape[i]} beside "
                               f"{sequence_axis[0]}; cannot tell what it is")
        mapped[i] = sequence_axis[0]
    for i, a in enumerate(mapped):
        if a == "Q":
            mapped[i] = "_"
        elif a not in "TZCcYX" and shape[i] > 1:
            raise CellwetError(f"{path}: axis {a!r} of length {shape[i]} (axes {axes}) is not "
                               "supported (cellwet reads T, Z, C, Y, X)")
        elif a not in "TZCcYX":
            mapped[i] = "_"
    return mapped, notes


def _build_tiff_stack(path: Path, tf, log, *, channel, series, sequence_axis) -> Stack:
    real = _real_series(tf)
    if series is None:
        if len(real) > 1:
            shapes = ", ".join(f"{i}: {tuple(tf.series[i].shape)}" for i in real[:4])
            raise CellwetError(f"{path}: holds {len(real)} series (positions or images: {shapes}"
                               f"{', ...' if len(real) > 4 else ''}); pass --series 0..{len(real) - 1}")
        si = 0
    else:
        if series >= len(real):
            raise CellwetError(f"{path}: --series {series}: the file holds {len(real)} series "
                               f"(0..{len(real) - 1})")
        si = real[series]
    s = tf.series[si]
    shape = tuple(int(n) for n in s.shape)
    axes = s.axes.upper()
    _check_truncation(path, tf, s, si, log, axes, shape)
    if "Y" not in axes or "X" not in axes:
        raise CellwetError(f"{path}: no image plane (axes {axes}, shape {shape})")
    mapped, notes = _map_axes(path, tf, axes, shape, sequence_axis)
    chans = [i for i, a in enumerate(mapped) if a in "Cc" and shape[i] > 1]
    if len(chans) > 1:
        raise CellwetError(f"{path}: holds both channels and colour samples (axes {axes}, shape "
                           f"{shape}); split them first")
    chan_pos = chans[0] if chans else None
    n_ch = shape[chan_pos] if chan_pos is not None else 1
    keep = [i for i, a in enumerate(mapped) if a in "TZYX"]
    stored = "".join(mapped[i] for i in keep)
    if not stored.endswith("YX"):
        raise CellwetError(f"{path}: axes {axes}: the plane is not stored as Y then X after the other "
                           "axes; cellwet cannot read it")
    if np.dtype(s.dtype).kind not in "uifb":
        raise CellwetError(f"{path}: pixel type {np.dtype(s.dtype)} is not an intensity image "
                           "(expected integer or float pixels)")
    # the stack's axes in the order T, Z, Y, X whatever order the file stores them in: the
    # planes are found by each axis's role (TiffPlanes.index_of), not by its position
    keep.sort(key=lambda i: "TZYX".index(mapped[i]))
    data_axes = "".join(mapped[i] for i in keep)
    if stored != data_axes:
        order = f" (OME DimensionOrder {_dimension_order(tf, si)})" if tf.is_ome else ""
        notes.append(f"stored as {stored}{order}: read as {data_axes}")
    index_of = {i: {"T": "t", "Z": "z", "C": "c", "c": "c"}.get(a) for i, a in enumerate(mapped)}
    reader = TiffPlanes(path, tf, si, "".join(mapped).replace("c", "C"), shape, index_of=index_of,
                        channel=0, byteorder=tf.byteorder, dataoffset=s.dataoffset, dtype=np.dtype(s.dtype))
    try:
        channel = _choose_channel(path, reader, mapped, chan_pos, n_ch, channel, notes)
    except CellwetError:
        reader.close()
        raise
    meta = file_meta(tf, si, str(path))
    st = Stack(path, data_axes, tuple(shape[i] for i in keep), np.dtype(s.dtype).newbyteorder("="),
               meta.get("pixel_size_um"), meta.get("frame_interval_s"), meta.get("z_step_um"),
               meta.get("pixel_size_source"), meta.get("frame_interval_source"),
               channel=channel, n_channels=n_ch, series=0 if series is None else series,
               notes=notes + ([f"metadata: {meta['problem']}"] if meta.get("problem") else []),
               _reader=reader)
    if tf.pages[0].compression != 1 and s.dataoffset is None:
        st.notes.append(f"compressed ({tf.pages[0].compression.name}); one open file for all frames")
    try:
        check_square(st, meta)
    except CellwetError:
        st.close()
        raise
    return st


def _dimension_order(tf, si: int) -> str:
    """The OME DimensionOrder of image ``si`` as the XML states it (for the notes), or '?'."""
    orders = re.findall(r'DimensionOrder="(\w+)"', tf.ome_metadata or "")
    return orders[si] if si < len(orders) else (orders[0] if orders else "?")


def _choose_channel(path: Path, reader: TiffPlanes, mapped, chan_pos, n_ch: int, channel, notes) -> int | None:
    """The channel to read (set on ``reader``): refused when several differ and none is given."""
    if n_ch > 1:
        kind = "colour samples" if mapped[chan_pos] == "c" else "channels (axis C)"
        if channel is None:
            if mapped[chan_pos] == "c":
                planes = []
                for c in range(n_ch):
                    reader.channel = c
                    planes.append(reader.plane(0, 0))
                if all(np.array_equal(planes[0], p) for p in planes[1:]):
                    channel = 0
                    notes.append(f"{n_ch} identical colour samples (grey saved as colour) read as one")
            if channel is None:
                raise CellwetError(f"{path}: holds {n_ch} {kind}; pass --channel 0..{n_ch - 1} "
                                   "to choose one")
        elif channel >= n_ch:
            raise CellwetError(f"{path}: --channel {channel}: the file holds {n_ch} {kind} "
                               f"(0..{n_ch - 1})")
        reader.channel = channel
        return channel
    if channel not in (None, 0):
        raise CellwetError(f"{path}: --channel {channel}: the file holds one channel")
    return None


def write_ome_tiff(path: str | Path, data: np.ndarray, *, axes: str, pixel_size_um: float,
                   frame_interval_s: float | None = None, z_step_um: float | None = None,
                   description: str | None = None) -> None:
    """Write an OME-TIFF with physical metadata (atomically; the same data give the same bytes).

    Parameters
    ----------
    path : str or Path
        The file to write.
    data : numpy.ndarray
        The image, its axes named by ``axes`` (e.g. ``"TYX"``, ``"TZYX"``).
    axes : str
        The axes of ``data``.
    pixel_size_um, frame_interval_s, z_step_um : float
        The physical metadata (``PhysicalSizeX/Y`` in um, ``TimeIncrement`` in s,
        ``PhysicalSizeZ`` in um).
    description : str, optional
        What the image holds, in words: the OME ``Image``'s ``Description`` element (read back by
        ``ome_types.from_xml(TiffFile(path).ome_metadata).images[0].description``; Fiji shows it
        in Bio-Formats' metadata). None writes none.
    """
    import hashlib
    import io
    import uuid

    import tifffile

    meta = {"axes": axes, "PhysicalSizeX": pixel_size_um, "PhysicalSizeXUnit": "µm",
            "PhysicalSizeY": pixel_size_um, "PhysicalSizeYUnit": "µm"}
    if frame_interval_s is not None:
        meta.update(TimeIncrement=frame_interval_s, TimeIncrementUnit="s")
    if z_step_um is not None:
        meta.update(PhysicalSizeZ=z_step_um, PhysicalSizeZUnit="µm")
    if description is not None:
        meta["Description"] = str(description)
    # a UUID derived from the content and no timestamp: the same data give the same bytes
    digest = hashlib.sha256(np.ascontiguousarray(data).tobytes() + repr(sorted(meta.items())).encode())
    meta["UUID"] = f"urn:uuid:{uuid.UUID(bytes=digest.digest()[:16])}"
    buf = io.BytesIO()
    tifffile.imwrite(buf, data, ome=True, metadata=meta, photometric="minisblack", datetime=False)
    atomic_write_bytes(path, buf.getvalue())
