"""Reading microscopy: TIFF, OME-TIFF, ImageJ hyperstacks, MetaMorph and folders of per-frame TIFFs.

Frames are read lazily (one page at a time through one open file, or by a positioned read of one
plane where the data are contiguous and uncompressed), so a stack larger than memory is processed
with a peak of a few frames. Compressed TIFFs (LZW, zlib, zstd, JPEG, ...) are decoded by
``imagecodecs``.

How a file is read is stated, never guessed silently (docs/formats.md):

* axes come from the file's own metadata (OME, ImageJ, tifffile's shape); an axis whose meaning the
  file does not state (a plain 3D TIFF) is the ``sequence_axis`` the caller asks for (time for
  ``track``, z for a z-stack); two such axes (a plain 4D TIFF) are refused;
* channels (a C axis, or colour samples) are chosen by ``channel``; several different channels
  without one are refused; colour samples that are all equal (grey saved as RGB) are read as one;
* a file holding several series (positions) needs ``series``;
* the data are read in the file's byte order; a truncated or corrupt file is reported as such;
* pixel size and frame interval come from the metadata (OME ``PhysicalSizeX``, ``TimeIncrement``
  or per-plane ``DeltaT``; ImageJ calibration and ``finterval``; MetaMorph calibration) or explicit
  arguments; a missing value is an error, a value given both ways that disagrees (by more than 1%)
  is an error too, never a silent choice; :attr:`Stack.pixel_size_source` and
  :attr:`Stack.frame_interval_source` record where each came from.
"""

from __future__ import annotations

import logging
import math
import os
import re
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.outputs import atomic_write_bytes

_UNIT_TO_UM = {"um": 1.0, "µm": 1.0, "μm": 1.0, "micron": 1.0, "microns": 1.0, "\\u00b5m": 1.0,
               "micrometer": 1.0, "nm": 1e-3, "nanometer": 1e-3, "pm": 1e-6, "å": 1e-4, "a": 1e-4,
               "mm": 1e3, "millimeter": 1e3, "cm": 1e4, "centimeter": 1e4, "m": 1e6, "meter": 1e6,
               "inch": 25.4e3, "in": 25.4e3}
_UNCALIBRATED = {"pixel", "pixels", "px", "", "none"}
_TIME_TO_S = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3, "msec": 1e-3,
              "µs": 1e-6, "us": 1e-6, "ns": 1e-9, "min": 60.0, "minute": 60.0, "minutes": 60.0,
              "h": 3600.0, "hr": 3600.0, "hour": 3600.0, "hours": 3600.0}
VENDOR_SUFFIXES = {".czi": ("Zeiss CZI", "bioio-czi"), ".nd2": ("Nikon ND2", "bioio-nd2"),
                   ".lif": ("Leica LIF", "bioio-lif"), ".oib": ("Olympus OIB", "bioio-bioformats"),
                   ".oir": ("Olympus OIR", "bioio-bioformats"), ".vsi": ("Olympus VSI", "bioio-bioformats"),
                   ".ims": ("Imaris IMS", "bioio-imaris")}
_CORRUPT_HINTS = ("invalid page offset", "invalid value offset", "corrupted", "failed to reshape",
                  "truncated", "invalid tag", "unexpected end", "not enough")


def _unit_um(unit, source: str, what: str) -> float | None:
    """um per ``unit``; None for an uncalibrated unit (pixel); an unknown unit is an error."""
    u = str(unit).strip()
    if u.lower() in _UNCALIBRATED:
        return None
    for cand in (u, u.lower(), u.replace("\\u00B5", "µ"), u.lower().replace("\\u00b5", "µ")):
        if cand in _UNIT_TO_UM:
            return _UNIT_TO_UM[cand]
    raise CellwetError(f"{source}: {what} unit {u!r} is not a length unit cellwet knows "
                       f"(um, nm, mm, cm, m, inch); pass --pixel-size-um")


def _time_s(unit, source: str) -> float:
    u = str(unit).strip()
    for cand in (u, u.lower()):
        if cand in _TIME_TO_S:
            return _TIME_TO_S[cand]
    raise CellwetError(f"{source}: time unit {u!r} is not one cellwet knows (s, ms, min, h); "
                       "pass --frame-interval-s")


def _positive(v) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) and f > 0 else None


@dataclass
class Stack:
    """A lazily read image stack of one channel: ``frame(t, z=0)`` returns one 2D array.

    ``axes`` and ``shape`` describe the data as read (the channel axis removed: ``channel`` says
    which was taken), e.g. ``"TYX"``, ``"TZYX"``, ``"ZYX"``, ``"YX"``. Use as a context manager
    (or call :meth:`close`) to close the file it keeps open."""

    path: Path
    axes: str
    shape: tuple[int, ...]
    dtype: np.dtype
    pixel_size_um: float | None
    frame_interval_s: float | None
    z_step_um: float | None
    pixel_size_source: str | None = None
    frame_interval_source: str | None = None
    channel: int | None = None
    n_channels: int = 1
    series: int = 0
    notes: list[str] = field(default_factory=list)
    _files: list[Path] | None = None
    _reader: "_TiffReader | None" = None

    @property
    def n_frames(self) -> int:
        return self.shape[self.axes.index("T")] if "T" in self.axes else 1

    @property
    def n_slices(self) -> int:
        return self.shape[self.axes.index("Z")] if "Z" in self.axes else 1

    @property
    def frame_shape(self) -> tuple[int, int]:
        return self.shape[-2], self.shape[-1]

    def frame(self, t: int = 0, z: int = 0) -> np.ndarray:
        """One 2D plane, as a new array in native byte order (never a view into the file)."""
        for name, v, n in (("frame", t, self.n_frames), ("z slice", z, self.n_slices)):
            if not 0 <= v < n:
                raise CellwetError(f"{self.path}: {name} {v} out of range 0..{n - 1}")
        if self._files is not None:
            a = _read_plain(self._files[t], self.frame_shape)
        else:
            a = self._reader.plane(t, z)
        return np.ascontiguousarray(a).astype(a.dtype.newbyteorder("="), copy=True)

    def frames(self, z: int = 0):
        for t in range(self.n_frames):
            yield self.frame(t, z)

    def info(self) -> dict:
        """What the outputs record about how the file was read."""
        return dict(path=str(self.path), axes=self.axes, shape=list(self.shape),
                    n_frames=self.n_frames, channel=self.channel, n_channels=self.n_channels,
                    series=self.series, pixel_size_um=self.pixel_size_um,
                    pixel_size_source=self.pixel_size_source, frame_interval_s=self.frame_interval_s,
                    frame_interval_source=self.frame_interval_source, notes=list(self.notes))

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()

    def __enter__(self) -> "Stack":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


class _TiffReader:
    """Reads planes of one series through one open ``TiffFile`` (compressed pages), or by
    positioned reads in the file's byte order (contiguous uncompressed data)."""

    def __init__(self, path: Path, tf, series_index: int, file_axes: str, file_shape: tuple,
                 index_of: dict, chan_pos: int | None, channel: int, byteorder: str,
                 dataoffset: int | None, dtype: np.dtype):
        self.path, self.tf, self.series_index = path, tf, series_index
        self.file_axes, self.file_shape = file_axes, tuple(file_shape)
        self.index_of = index_of  # file axis position -> "t" | "z" | "c" | None
        self.chan_pos, self.channel = chan_pos, channel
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
            first_page_axis = lead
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
                                   f"({_exc_line(exc)}); the file is truncated or corrupt") from None
            first_page_axis = lead
        # axes stored inside the block read (planar samples, interleaved samples): pick by role
        for pos in range(len(self.file_shape) - 1, first_page_axis - 1, -1):
            if self.file_axes[pos] in "YX":
                continue
            role = self.index_of.get(pos)
            a = np.take(a, {"t": t, "z": z, "c": self.channel}.get(role, 0),
                        axis=pos - first_page_axis)
        if a.ndim != 2:
            raise CellwetError(f"{self.path}: unsupported plane shape {a.shape}")
        return a

    def close(self) -> None:
        if self.tf is not None:
            self.tf.close()
            self.tf = None


def _exc_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


@contextmanager
def _tifffile_log(name: str = "tifffile"):
    """Collect what tifffile (or ``name``) logs (tifffile reports truncated and corrupt files
    there) instead of letting it reach the user's terminal as extra lines."""
    logger = logging.getLogger(name)
    records: list[str] = []

    class _H(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    h = _H(level=logging.WARNING)
    old_prop = logger.propagate
    logger.addHandler(h)
    logger.propagate = False
    try:
        yield records
    finally:
        logger.removeHandler(h)
        logger.propagate = old_prop


def _read_plain(path: Path, expected_shape=None) -> np.ndarray:
    import tifffile

    with _tifffile_log() as log:
        try:
            a = tifffile.imread(path)
        except Exception as exc:  # tifffile raises several types for corrupt files
            raise CellwetError(f"{path}: cannot read as TIFF ({_exc_line(exc)})") from None
    if log and any(h in " ".join(log).lower() for h in _CORRUPT_HINTS):
        raise CellwetError(f"{path}: file is truncated or corrupt (tifffile: {log[0]})")
    if a.ndim != 2:
        raise CellwetError(f"{path}: expected one 2D frame per file, got shape {a.shape}")
    if expected_shape is not None and tuple(a.shape) != tuple(expected_shape):
        raise CellwetError(f"{path}: frame of size {a.shape}, the folder's first frame is "
                           f"{tuple(expected_shape)}")
    return a


# ------------------------------------------------------------------------------- metadata
def _ome_metadata(xml: str, series_index: int = 0, source: str = "") -> dict:
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        return {"problem": f"its OME-XML metadata is malformed ({exc})"}
    pixels = [el for el in root.iter() if el.tag.endswith("}Pixels") or el.tag == "Pixels"]
    if not pixels:
        return {"problem": "its OME-XML metadata holds no Pixels element"}
    pix = pixels[series_index] if series_index < len(pixels) else pixels[0]
    out: dict = {}
    sx, sy = _positive(pix.get("PhysicalSizeX")), _positive(pix.get("PhysicalSizeY"))
    if sx is not None:
        fx = _unit_um(pix.get("PhysicalSizeXUnit", "µm"), source, "OME PhysicalSizeX")
        if fx is not None:
            out["pixel_size_um"] = sx * fx
            out["pixel_size_source"] = "OME PhysicalSizeX"
            if sy is not None:
                fy = _unit_um(pix.get("PhysicalSizeYUnit", "µm"), source, "OME PhysicalSizeY")
                if fy is not None:
                    out["pixel_size_y_um"] = sy * fy
    sz = _positive(pix.get("PhysicalSizeZ"))
    if sz is not None:
        fz = _unit_um(pix.get("PhysicalSizeZUnit", "µm"), source, "OME PhysicalSizeZ")
        if fz is not None:
            out["z_step_um"] = sz * fz
    ti = _positive(pix.get("TimeIncrement"))
    if ti is not None:
        out["frame_interval_s"] = ti * _time_s(pix.get("TimeIncrementUnit", "s"), source)
        out["frame_interval_source"] = "OME TimeIncrement"
    else:
        times: dict[int, float] = {}
        for pl in pix:
            if not pl.tag.endswith("Plane") or pl.get("DeltaT") is None:
                continue
            if int(pl.get("TheZ", 0)) != 0 or int(pl.get("TheC", 0)) != 0:
                continue
            try:
                dtv = float(pl.get("DeltaT")) * _time_s(pl.get("DeltaTUnit", "s"), source)
            except ValueError:
                continue
            times.setdefault(int(pl.get("TheT", 0)), dtv)
        if len(times) >= 2:
            ts = np.array([times[k] for k in sorted(times)])
            d = np.diff(ts)
            med = float(np.median(d))
            if not med > 0 or not np.isfinite(d).all():
                raise CellwetError(f"{source}: OME DeltaT of the planes is not increasing")
            if np.abs(d - med).max() > 0.05 * med:
                raise CellwetError(f"{source}: OME DeltaT gives irregular frame intervals "
                                   f"({d.min():g} to {d.max():g} s); cellwet needs a regular interval")
            out["frame_interval_s"] = med
            out["frame_interval_source"] = "OME Plane DeltaT"
    return out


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
    if _positive(md.get("finterval")) is not None:
        out["frame_interval_s"] = float(md["finterval"]) * _time_s(md.get("tunit", "s"), source)
        out["frame_interval_source"] = "ImageJ finterval"
    unit = md.get("unit")
    f = None if unit is None else _unit_um(unit, source, "ImageJ calibration")
    if f is not None:
        if _positive(md.get("spacing")) is not None:
            out["z_step_um"] = float(md["spacing"]) * f
        x, y = _resolution_um(tf.pages[0], f)
        if x is not None:
            out["pixel_size_um"], out["pixel_size_source"] = x, f"ImageJ calibration (unit {unit})"
            if y is not None:
                out["pixel_size_y_um"] = y
    return out


def _metamorph_metadata(tf, source: str) -> dict:
    out: dict = {}
    if tf.is_stk:
        md = tf.stk_metadata or {}
        x, y = _positive(md.get("XCalibration")), _positive(md.get("YCalibration"))
        unit = md.get("CalibrationUnits", "um")
        f = _unit_um(unit, source, "MetaMorph calibration") if x is not None else None
        if f is not None:
            out["pixel_size_um"], out["pixel_size_source"] = x * f, "MetaMorph STK calibration"
            if y is not None:
                out["pixel_size_y_um"] = y * f
    elif tf.is_metaseries:
        md = (tf.metaseries_metadata or {}).get("PlaneInfo", {})
        x = _positive(md.get("spatial-calibration-x"))
        y = _positive(md.get("spatial-calibration-y"))
        unit = md.get("spatial-calibration-units", "um")
        f = _unit_um(unit, source, "MetaSeries calibration") if x is not None else None
        if f is not None:
            out["pixel_size_um"], out["pixel_size_source"] = x * f, "MetaSeries spatial-calibration-x"
            if y is not None:
                out["pixel_size_y_um"] = y * f
    return out


def _lsm_metadata(tf) -> dict:
    md = tf.lsm_metadata or {}
    out: dict = {}
    x, y = _positive(md.get("VoxelSizeX")), _positive(md.get("VoxelSizeY"))
    if x is not None:  # metres
        out["pixel_size_um"], out["pixel_size_source"] = x * 1e6, "Zeiss LSM VoxelSizeX"
        if y is not None:
            out["pixel_size_y_um"] = y * 1e6
    z = _positive(md.get("VoxelSizeZ"))
    if z is not None:
        out["z_step_um"] = z * 1e6
    t = _positive(md.get("TimeIntervall"))
    if t is not None and md.get("DimensionTime", 1) > 1:
        out["frame_interval_s"], out["frame_interval_source"] = t, "Zeiss LSM TimeIntervall"
    return out


def _file_meta(tf, series_index: int, source: str) -> dict:
    problem = None
    if tf.is_ome and tf.ome_metadata:
        m = _ome_metadata(tf.ome_metadata, series_index, source)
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
    if m and _positive(m.group(1)) is not None:
        out["pixel_size_um"], out["pixel_size_source"] = float(m.group(1)), "TIFF description"
    if problem:
        out["problem"] = problem
    return out


def reconcile(name: str, from_file: float | None, given: float | None, source: str) -> float | None:
    """One value from metadata and/or an explicit argument; disagreement is an error."""
    if from_file is not None and given is not None:
        if abs(from_file - given) > 0.01 * abs(given):
            raise CellwetError(f"{source}: {name} is {from_file:g} in the file metadata but "
                               f"{given:g} was given; remove one or make them agree")
        return given
    return given if given is not None else from_file


# ------------------------------------------------------------------------------- folders
_NUM = re.compile(r"(\d+)")


def frame_files(folder: Path) -> list[Path]:
    """The per-frame TIFFs of a folder in natural order (``t2`` before ``t10``). A folder whose
    order is ambiguous is refused: names of different patterns, more than one varying number
    (``s1_t1, s2_t1``: positions and times), or two names with the same number (``t01``, ``t1``)."""
    import tifffile

    files = [p for p in folder.iterdir() if p.suffix.lower() in (".tif", ".tiff")
             and not p.name.startswith(".") and p.is_file()]
    if not files:
        raise CellwetError(f"{folder}: folder holds no .tif files")
    files = [Path(f) for f in tifffile.natural_sorted([str(f) for f in files])]
    if len(files) == 1:
        return files
    parts = [_NUM.split(f.stem) for f in files]
    texts = {tuple(p[0::2]) for p in parts}
    if len(texts) > 1:
        a, b = sorted(texts)[:2]
        raise CellwetError(f"{folder}: the frame files follow different name patterns "
                           f"({'#'.join(a)!r} and {'#'.join(b)!r}, # a number); the frame order is "
                           "ambiguous: keep one movie's frames in the folder")
    nums = np.array([[int(x) for x in p[1::2]] for p in parts])
    varying = [j for j in range(nums.shape[1]) if len(set(nums[:, j])) > 1] if nums.size else []
    if len(varying) != 1:
        raise CellwetError(f"{folder}: the frame files' names differ in "
                           f"{'no number' if not varying else f'{len(varying)} numbers'}; the frame "
                           "order is ambiguous: name them with one frame number (e.g. cells_t1.tif, "
                           "cells_t2.tif, ...)")
    key = nums[:, varying[0]]
    if len(set(key.tolist())) != len(key):
        dup = sorted(f.name for f, k in zip(files, key) if (key == k).sum() > 1)[:2]
        raise CellwetError(f"{folder}: frame files {dup[0]} and {dup[1]} carry the same frame number; "
                           "the frame order is ambiguous")
    order = np.argsort(key, kind="stable")
    return [files[i] for i in order]


# ------------------------------------------------------------------------------- opening
def _check_positive_arg(v, name: str) -> None:
    if v is None:
        return
    try:
        ok = math.isfinite(float(v)) and float(v) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CellwetError(f"{name}: expected a finite positive number, got {v!r}")


def open_stack(path: str | Path, *, pixel_size_um: float | None = None,
               frame_interval_s: float | None = None, require_time: bool = False,
               require_pixel: bool = True, channel: int | None = None, series: int | None = None,
               sequence_axis: str = "T") -> Stack:
    """Open a stack lazily and settle its axes, channel, series and physical metadata.

    ``sequence_axis`` ("T" or "Z") is what an axis the file does not name means (a plain 3D TIFF's
    first axis); ``channel`` and ``series`` choose among several (refused when needed and absent).
    """
    path = Path(path)
    _check_positive_arg(pixel_size_um, "--pixel-size-um")
    _check_positive_arg(frame_interval_s, "--frame-interval-s")
    for v, n in ((channel, "--channel"), (series, "--series")):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0):
            raise CellwetError(f"{n}: expected an integer >= 0, got {v!r}")
    if not path.exists():
        raise CellwetError(f"{path}: no such file or folder")
    if path.is_dir():
        stack = _open_folder(path, channel=channel, series=series)
    else:
        if path.suffix.lower() in VENDOR_SUFFIXES:
            stack = open_with_bioio(path, channel=channel, series=series)
        else:
            stack = _open_tiff(path, channel=channel, series=series, sequence_axis=sequence_axis)
    try:
        _settle_physical(stack, pixel_size_um, frame_interval_s, require_time=require_time,
                         require_pixel=require_pixel)
    except BaseException:
        stack.close()
        raise
    return stack


def _settle_physical(stack: Stack, pixel_size_um, frame_interval_s, *, require_time, require_pixel):
    path = stack.path
    for given, attr, name, arg in ((pixel_size_um, "pixel_size", "pixel size (um)", "--pixel-size-um"),
                                   (frame_interval_s, "frame_interval", "frame interval (s)",
                                    "--frame-interval-s")):
        unit_attr = f"{attr}_um" if attr == "pixel_size" else f"{attr}_s"
        from_file = getattr(stack, unit_attr)
        src = getattr(stack, f"{attr}_source")
        value = reconcile(name, from_file, None if given is None else float(given),
                          f"{path} ({src})" if src else str(path))
        setattr(stack, unit_attr, value)
        if given is not None:
            setattr(stack, f"{attr}_source",
                    f"{arg}" + (f" (agrees with {src})" if from_file is not None else ""))
    why = next((n.split("metadata: ", 1)[1] for n in stack.notes if n.startswith("metadata: ")), None)
    why = f" ({why})" if why else ""
    if require_pixel and stack.pixel_size_um is None:
        raise CellwetError(f"{path}: no pixel size in the file metadata{why}; pass --pixel-size-um")
    if require_time and stack.n_frames > 1 and stack.frame_interval_s is None:
        raise CellwetError(f"{path}: no frame interval in the file metadata{why}; pass --frame-interval-s")


def _vendor_format(path: Path) -> None:
    """Refuse a vendor file when the optional extra is missing (one line naming it)."""
    name, plugin = VENDOR_SUFFIXES[path.suffix.lower()]
    try:
        import bioio  # noqa: F401
    except ImportError:
        raise CellwetError(f"{path}: {name} files need the optional extra 'vendor' "
                           f"(pip install 'cellwet[vendor]': bioio and {plugin}); or convert the "
                           "file to OME-TIFF (e.g. with Fiji's Bio-Formats)") from None


class _BioioReader:
    """Planes of one scene through a ``bioio.BioImage`` (vendor formats)."""

    def __init__(self, img, sample_axis: bool, channel: int):
        self.img, self.sample_axis, self.channel = img, sample_axis, channel

    def plane(self, t: int, z: int) -> np.ndarray:
        if self.sample_axis:
            a = self.img.get_image_data("YXS", T=t, Z=z, C=0)
            return np.asarray(a[..., self.channel])
        return np.asarray(self.img.get_image_data("YX", T=t, C=self.channel, Z=z))

    def close(self) -> None:
        self.img = None


def _bioio_seconds(v) -> float | None:
    """A bioio time interval (a pint quantity or a timedelta) in s, else None."""
    import datetime

    try:
        if isinstance(v, datetime.timedelta):
            return _positive(v.total_seconds())
        if hasattr(v, "to") and hasattr(v, "magnitude"):
            return _positive(v.to("s").magnitude)
    except Exception:
        return None
    return None


def open_with_bioio(path: Path, *, channel=None, series=None) -> Stack:
    """Read a vendor file (CZI, ND2, LIF, ...) through bioio and its plugin; axes T, C, Z, Y, X
    (and S, colour samples) come from bioio, channels and scenes are chosen as for a TIFF
    (``channel``, ``series``), and the pixel size and frame interval it reports go through
    cellwet's own checks (square pixels, reconciliation with given values)."""
    _vendor_format(path) if path.suffix.lower() in VENDOR_SUFFIXES else None
    from bioio import BioImage

    import warnings

    name = VENDOR_SUFFIXES.get(path.suffix.lower(), (path.suffix, "a bioio plugin for it"))
    try:
        with _tifffile_log("bioio"), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # plugins' own deprecations
            img = BioImage(path)
            scenes = list(img.scenes)
    except Exception as exc:
        raise CellwetError(f"{path}: bioio cannot read it ({_exc_line(exc)[:160]}); is "
                           f"{name[1]} installed?") from None
    if series is None and len(scenes) > 1:
        raise CellwetError(f"{path}: holds {len(scenes)} scenes (series); pass --series "
                           f"0..{len(scenes) - 1}")
    si = series or 0
    if si >= len(scenes):
        raise CellwetError(f"{path}: --series {si}: the file holds {len(scenes)} scenes "
                           f"(0..{len(scenes) - 1})")
    try:
        img.set_scene(scenes[si])
        dims = {a: int(n) for a, n in zip(img.dims.order, img.shape)}
        sizes = img.physical_pixel_sizes
    except Exception as exc:
        raise CellwetError(f"{path}: bioio cannot read scene {si} ({_exc_line(exc)})") from None
    for a, n in dims.items():
        if a not in "TCZYXS" and n > 1:
            raise CellwetError(f"{path}: axis {a!r} of length {n} is not supported")
    sample_axis = dims.get("S", 1) > 1
    if sample_axis and dims.get("C", 1) > 1:
        raise CellwetError(f"{path}: holds both channels and colour samples; split them first")
    n_ch = dims.get("S", 1) if sample_axis else dims.get("C", 1)
    if n_ch > 1 and channel is None:
        raise CellwetError(f"{path}: holds {n_ch} channels; pass --channel 0..{n_ch - 1}")
    if channel is not None and channel >= n_ch:
        raise CellwetError(f"{path}: --channel {channel}: the file holds {n_ch} channel(s) "
                           f"(0..{n_ch - 1})")
    axes = "".join(a for a in "TZ" if dims.get(a, 1) > 1) + "YX"
    shape = tuple(dims[a] for a in axes)
    px, py = _positive(getattr(sizes, "X", None)), _positive(getattr(sizes, "Y", None))
    reader = _BioioReader(img, sample_axis, channel or 0)
    st = Stack(path, axes, shape, np.dtype(img.dtype), px,
               _bioio_seconds(getattr(img, "time_interval", None)), _positive(getattr(sizes, "Z", None)),
               "bioio physical_pixel_sizes" if px else None, None,
               channel=channel if n_ch > 1 else None, n_channels=n_ch, series=si, _reader=reader)
    if st.frame_interval_s is not None:
        st.frame_interval_source = "bioio time_interval"
    st.notes.append(f"read through bioio ({type(img.reader).__module__.split('.')[0]})")
    _check_square(st, {"pixel_size_y_um": py})
    return st


def _open_folder(path: Path, *, channel, series) -> Stack:
    import tifffile

    if series not in (None, 0):
        raise CellwetError(f"{path}: --series {series}: a folder of frames holds one series")
    if channel not in (None, 0):
        raise CellwetError(f"{path}: --channel {channel}: the folder's frames hold one channel each")
    files = frame_files(path)
    shape0 = dtype0 = None
    meta: dict = {}
    for i, f in enumerate(files):
        with _tifffile_log() as log:
            try:
                with tifffile.TiffFile(f) as tf:
                    if len(tf.pages) != 1 or len(tf.series[0].shape) != 2:
                        raise CellwetError(f"{f}: expected one 2D frame per file in a folder of "
                                           f"frames, got shape {tuple(tf.series[0].shape)}")
                    page = tf.pages[0]
                    shp, dt = tuple(page.shape), np.dtype(page.dtype)
                    _check_page_bounds(f, tf, [page])
                    if i == 0:
                        meta = _file_meta(tf, 0, str(f))
            except CellwetError:
                raise
            except Exception as exc:
                raise CellwetError(f"{f}: cannot read as TIFF ({_exc_line(exc)})") from None
        if log and any(h in " ".join(log).lower() for h in _CORRUPT_HINTS):
            raise CellwetError(f"{f}: file is truncated or corrupt (tifffile: {log[0]})")
        if i == 0:
            shape0, dtype0 = shp, dt
        elif shp != shape0 or dt != dtype0:
            raise CellwetError(f"{f}: frame {i} is {shp[0]}x{shp[1]} {dt}, the folder's first frame "
                               f"({files[0].name}) is {shape0[0]}x{shape0[1]} {dtype0}; a folder must "
                               "hold frames of one size and type")
    st = Stack(path, "TYX", (len(files),) + shape0, dtype0, meta.get("pixel_size_um"),
               meta.get("frame_interval_s"), None, meta.get("pixel_size_source"),
               meta.get("frame_interval_source"), _files=files)
    st.notes.append(f"{len(files)} frame files in natural order: {files[0].name} ... {files[-1].name}")
    _check_square(st, meta)
    return st


def _check_square(st: Stack, meta: dict) -> None:
    y = meta.get("pixel_size_y_um")
    if st.pixel_size_um is not None and y is not None and abs(y - st.pixel_size_um) > 0.01 * st.pixel_size_um:
        raise CellwetError(f"{st.path}: pixels are not square ({st.pixel_size_um:g} x {y:g} um, "
                           f"{st.pixel_size_source}); cellwet needs square pixels")


def _check_page_bounds(path: Path, tf, pages) -> None:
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


def _open_tiff(path: Path, *, channel, series, sequence_axis) -> Stack:
    import tifffile

    src = str(path)
    with _tifffile_log() as log:
        try:
            tf = tifffile.TiffFile(path)
        except Exception as exc:
            raise CellwetError(f"{path}: cannot read as TIFF ({_exc_line(exc)})") from None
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
            raise CellwetError(f"{src}: cannot read as TIFF ({_exc_line(exc)})") from None
    return stack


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
    size = os.path.getsize(path)
    # ---- truncation and corruption, before anything is believed
    offset = s.dataoffset
    if offset is not None and offset + s.nbytes > size:
        raise CellwetError(f"{path}: file is truncated (the data need {offset + s.nbytes} bytes, "
                           f"the file has {size})")
    if offset is None:
        _check_page_bounds(path, tf, list(s.pages))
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
    if log and any(h in " ".join(log).lower() for h in _CORRUPT_HINTS):
        raise CellwetError(f"{path}: file is truncated or corrupt (tifffile: {log[0]})")
    if "Y" not in axes or "X" not in axes:
        raise CellwetError(f"{path}: no image plane (axes {axes}, shape {shape})")
    # ---- what each axis means
    interleaved = axes.endswith("S")
    notes: list[str] = []
    mapped = list(axes)
    for i, a in enumerate(axes):
        if a == "S":
            planar_default = (not interleaved and tf.is_shaped and not tf.is_imagej and not tf.is_ome)
            if planar_default:
                mapped[i] = "Q"  # tifffile's default for a plain (3|4, Y, X) array: not colour
                notes.append(f"the {shape[i]} planes stored as RGB planes by tifffile's default "
                             f"are read as {sequence_axis} (a plain stack, not colour)")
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
                         f"{sequence_axis}")
    unknown = [i for i, a in enumerate(mapped) if a == "Q" and shape[i] > 1]
    if len(unknown) > 1:
        raise CellwetError(f"{path}: a {len(shape)}D array of shape {shape} whose axes the file does "
                           "not name; cellwet cannot tell time from z or channels: save it as an "
                           "ImageJ hyperstack or OME-TIFF with axes")
    for i in unknown:
        if sequence_axis in mapped:
            raise CellwetError(f"{path}: axes {axes}: an unnamed axis of length {shape[i]} beside "
                               f"{sequence_axis}; cannot tell what it is")
        mapped[i] = sequence_axis
    for i, a in enumerate(mapped):
        if a == "Q":
            mapped[i] = "_"
        elif a not in "TZCcYX" and shape[i] > 1:
            raise CellwetError(f"{path}: axis {a!r} of length {shape[i]} (axes {axes}) is not "
                               "supported (cellwet reads T, Z, C, Y, X)")
        elif a not in "TZCcYX":
            mapped[i] = "_"
    chans = [i for i, a in enumerate(mapped) if a in "Cc" and shape[i] > 1]
    if len(chans) > 1:
        raise CellwetError(f"{path}: holds both channels and colour samples (axes {axes}, shape "
                           f"{shape}); split them first")
    chan_pos = chans[0] if chans else None
    n_ch = shape[chan_pos] if chan_pos is not None else 1
    byteorder = tf.byteorder
    index_of = {i: {"T": "t", "Z": "z", "C": "c", "c": "c"}.get(a) for i, a in enumerate(mapped)}
    reader = _TiffReader(path, tf, si, "".join(mapped).replace("c", "C"), shape, index_of,
                         chan_pos, 0, byteorder, offset, np.dtype(s.dtype))
    # ---- the channel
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
                reader.close()
                raise CellwetError(f"{path}: holds {n_ch} {kind}; pass --channel 0..{n_ch - 1} "
                                   "to choose one")
        elif channel >= n_ch:
            reader.close()
            raise CellwetError(f"{path}: --channel {channel}: the file holds {n_ch} {kind} "
                               f"(0..{n_ch - 1})")
        reader.channel = channel
    elif channel not in (None, 0):
        reader.close()
        raise CellwetError(f"{path}: --channel {channel}: the file holds one channel")
    else:
        channel = None
    keep = [i for i, a in enumerate(mapped) if a in "TZYX"]
    data_axes = "".join(mapped[i] for i in keep)
    order = "".join(a for a in "TZYX" if a in data_axes)
    if data_axes != order:
        reader.close()
        raise CellwetError(f"{path}: axes {axes}: the order {data_axes} is not supported "
                           "(expected time before z before the plane)")
    if np.dtype(s.dtype).kind not in "uifb":
        reader.close()
        raise CellwetError(f"{path}: pixel type {np.dtype(s.dtype)} is not an intensity image "
                           "(expected integer or float pixels)")
    meta = _file_meta(tf, si, str(path))
    st = Stack(path, data_axes, tuple(shape[i] for i in keep), np.dtype(s.dtype).newbyteorder("="),
               meta.get("pixel_size_um"), meta.get("frame_interval_s"), meta.get("z_step_um"),
               meta.get("pixel_size_source"), meta.get("frame_interval_source"),
               channel=channel, n_channels=n_ch, series=0 if series is None else series,
               notes=notes + ([f"metadata: {meta['problem']}"] if meta.get("problem") else []),
               _reader=reader)
    if tf.pages[0].compression != 1 and offset is None:
        st.notes.append(f"compressed ({tf.pages[0].compression.name}); one open file for all frames")
    try:
        _check_square(st, meta)
    except CellwetError:
        st.close()
        raise
    return st


def write_ome_tiff(path: str | Path, data: np.ndarray, *, axes: str, pixel_size_um: float,
                   frame_interval_s: float | None = None, z_step_um: float | None = None) -> None:
    """Write an OME-TIFF with physical metadata (atomically)."""
    import io

    import tifffile

    meta = {"axes": axes, "PhysicalSizeX": pixel_size_um, "PhysicalSizeXUnit": "µm",
            "PhysicalSizeY": pixel_size_um, "PhysicalSizeYUnit": "µm"}
    if frame_interval_s is not None:
        meta.update(TimeIncrement=frame_interval_s, TimeIncrementUnit="s")
    if z_step_um is not None:
        meta.update(PhysicalSizeZ=z_step_um, PhysicalSizeZUnit="µm")
    # a UUID derived from the content and no timestamp: the same data give the same bytes
    import hashlib
    import uuid

    digest = hashlib.sha256(np.ascontiguousarray(data).tobytes() + repr(sorted(meta.items())).encode())
    meta["UUID"] = f"urn:uuid:{uuid.UUID(bytes=digest.digest()[:16])}"
    buf = io.BytesIO()
    tifffile.imwrite(buf, data, ome=True, metadata=meta, photometric="minisblack", datetime=False)
    atomic_write_bytes(path, buf.getvalue())
