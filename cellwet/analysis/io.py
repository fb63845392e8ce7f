"""Reading microscopy: TIFF, OME-TIFF, ImageJ hyperstacks and folders of per-frame TIFFs.

Frames are read lazily (one page at a time, or by a positioned read of one plane where the data are contiguous), so a
stack larger than memory is processed with a peak of a few frames. The axes are worked out from
the OME or ImageJ metadata (or assumed ``TYX`` for a plain 3D TIFF, ``YX`` for 2D) and stated in
:attr:`Stack.axes`. Pixel size and frame interval come from the metadata or explicit arguments;
a missing value is an error, and a value given both ways that disagrees (by more than 1%) is an
error too, never a silent choice.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.outputs import atomic_write_bytes

_UNIT_TO_UM = {"um": 1.0, "µm": 1.0, "micron": 1.0, "microns": 1.0, "\\u00B5m": 1.0,
               "nm": 1e-3, "mm": 1e3, "m": 1e6}
_TIME_TO_S = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0}


@dataclass
class Stack:
    """A lazily read image stack: ``frame(t, z=0, c=0)`` returns one 2D array."""

    path: Path
    axes: str  # e.g. "TYX", "TZYX", "ZYX", "YX"
    shape: tuple[int, ...]
    dtype: np.dtype
    pixel_size_um: float | None
    frame_interval_s: float | None
    z_step_um: float | None
    _files: list[Path] | None = None
    _data_offset: int | None = None  # contiguous uncompressed data: byte offset of plane 0

    @property
    def n_frames(self) -> int:
        return self.shape[self.axes.index("T")] if "T" in self.axes else 1

    @property
    def n_slices(self) -> int:
        return self.shape[self.axes.index("Z")] if "Z" in self.axes else 1

    @property
    def frame_shape(self) -> tuple[int, int]:
        return self.shape[-2], self.shape[-1]

    def _page_index(self, t: int, z: int, c: int) -> int:
        idx = 0
        mult = 1
        for ax in reversed(self.axes[:-2]):
            n = self.shape[self.axes.index(ax)]
            v = {"T": t, "Z": z, "C": c}.get(ax, 0)
            if not 0 <= v < n:
                raise CellwetError(f"{self.path}: index {ax}={v} out of range 0..{n - 1}")
            idx += v * mult
            mult *= n
        return idx

    def frame(self, t: int = 0, z: int = 0, c: int = 0) -> np.ndarray:
        """One 2D plane, as a new array (never a view into the file)."""
        if self._files is not None:
            return _read_plain(self._files[t])
        if self._data_offset is not None:
            # a positioned read of one plane into private memory: unlike a memory map, it leaves
            # no file pages resident in this process (peak memory stays about one frame)
            i = self._page_index(t, z, c)
            n = int(np.prod(self.frame_shape))
            plane = np.fromfile(self.path, dtype=self.dtype, count=n,
                                offset=self._data_offset + i * n * self.dtype.itemsize)
            if plane.size != n:
                raise CellwetError(f"{self.path}: file is truncated (plane {i})")
            return plane.reshape(self.frame_shape).astype(self.dtype.newbyteorder("="), copy=False)
        import tifffile

        with tifffile.TiffFile(self.path) as tf:
            i = self._page_index(t, z, c)
            series = tf.series[0]
            pages = series.pages
            if i >= len(pages):
                raise CellwetError(f"{self.path}: file is truncated (plane {i} of {len(pages)})")
            return pages[i].asarray()

    def frames(self, z: int = 0, c: int = 0):
        for t in range(self.n_frames):
            yield self.frame(t, z, c)


def _read_plain(path: Path) -> np.ndarray:
    import tifffile

    try:
        a = tifffile.imread(path)
    except Exception as exc:  # tifffile raises several types for corrupt files
        raise CellwetError(f"{path}: cannot read as TIFF ({type(exc).__name__}: {exc})") from None
    if a.ndim != 2:
        raise CellwetError(f"{path}: expected a 2D frame, got shape {a.shape}")
    return a


def _ome_metadata(xml: str) -> dict:
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return {}
    pix = next((el for el in root.iter() if el.tag.endswith("Pixels")), None)
    if pix is None:
        return {}
    out: dict = {"axes": None}
    order = pix.get("DimensionOrder", "XYZCT")  # fastest first
    sizes = {a: int(pix.get(f"Size{a}", "1")) for a in "XYZCT"}
    axes = "".join(a for a in reversed(order) if a in "TZC" and sizes[a] > 1) + "YX"
    out["axes"] = axes
    if pix.get("PhysicalSizeX"):
        unit = pix.get("PhysicalSizeXUnit", "µm")
        out["pixel_size_um"] = float(pix.get("PhysicalSizeX")) * _UNIT_TO_UM.get(unit, 1.0)
    if pix.get("PhysicalSizeZ"):
        unit = pix.get("PhysicalSizeZUnit", "µm")
        out["z_step_um"] = float(pix.get("PhysicalSizeZ")) * _UNIT_TO_UM.get(unit, 1.0)
    if pix.get("TimeIncrement"):
        unit = pix.get("TimeIncrementUnit", "s")
        out["frame_interval_s"] = float(pix.get("TimeIncrement")) * _TIME_TO_S.get(unit, 1.0)
    return out


def _imagej_metadata(tf) -> dict:
    md = tf.imagej_metadata or {}
    out: dict = {}
    if md.get("finterval"):
        out["frame_interval_s"] = float(md["finterval"]) * _TIME_TO_S.get(md.get("tunit", "s"), 1.0)
    if md.get("spacing"):
        out["z_step_um"] = float(md["spacing"])
    page = tf.pages[0]
    xr = page.tags.get("XResolution")
    if xr is not None:
        num, den = xr.value
        if num:
            unit = md.get("unit", "um")
            unit = "um" if unit in ("micron", "\\u00B5m", "µm") else unit
            out["pixel_size_um"] = den / num * _UNIT_TO_UM.get(unit, 1.0)
    return out


def reconcile(name: str, from_file: float | None, given: float | None, source: str) -> float | None:
    """One value from metadata and/or an explicit argument; disagreement is an error."""
    if from_file is not None and given is not None:
        if abs(from_file - given) > 0.01 * abs(given):
            raise CellwetError(f"{source}: {name} is {from_file:g} in the file metadata but "
                               f"{given:g} was given; remove one or make them agree")
        return given
    return given if given is not None else from_file


def open_stack(path: str | Path, *, pixel_size_um: float | None = None,
               frame_interval_s: float | None = None, require_time: bool = False,
               require_pixel: bool = True) -> Stack:
    """Open a stack lazily and settle its axes and physical metadata."""
    import tifffile

    path = Path(path)
    if not path.exists():
        raise CellwetError(f"{path}: no such file or folder")
    for v, n in ((pixel_size_um, "pixel_size_um"), (frame_interval_s, "frame_interval_s")):
        if v is not None and not v > 0:
            raise CellwetError(f"{n}: expected a positive number, got {v!r}")
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".tif", ".tiff"))
        if not files:
            raise CellwetError(f"{path}: folder holds no .tif files")
        first = _read_plain(files[0])
        meta: dict = {}
        with tifffile.TiffFile(files[0]) as tf:
            meta = _file_meta(tf)
        stack = Stack(path, "TYX", (len(files),) + first.shape, first.dtype,
                      meta.get("pixel_size_um"), meta.get("frame_interval_s"), None, _files=files)
    else:
        try:
            tf = tifffile.TiffFile(path)
        except Exception as exc:
            raise CellwetError(f"{path}: cannot read as TIFF ({type(exc).__name__}: {exc})") from None
        with tf:
            meta = _file_meta(tf)
            series = tf.series[0]
            shape = tuple(series.shape)
            axes = meta.get("axes") or _series_axes(series.axes, shape)
            dtype = series.dtype
            offset = series.dataoffset  # None unless the planes are contiguous and uncompressed
        axes = axes if len(axes) == len(shape) else _series_axes(series.axes, shape)
        stack = Stack(path, axes, shape, np.dtype(dtype), meta.get("pixel_size_um"),
                      meta.get("frame_interval_s"), meta.get("z_step_um"), _data_offset=offset)
    stack.pixel_size_um = reconcile("pixel size (um)", stack.pixel_size_um, pixel_size_um, str(path))
    stack.frame_interval_s = reconcile("frame interval (s)", stack.frame_interval_s,
                                       frame_interval_s, str(path))
    if require_pixel and stack.pixel_size_um is None:
        raise CellwetError(f"{path}: no pixel size in the file metadata; pass --pixel-size-um")
    if require_time and stack.n_frames > 1 and stack.frame_interval_s is None:
        raise CellwetError(f"{path}: no frame interval in the file metadata; pass --frame-interval-s")
    return stack


def _file_meta(tf) -> dict:
    if tf.is_ome and tf.ome_metadata:
        m = _ome_metadata(tf.ome_metadata)
        if m:
            return m
    if tf.is_imagej:
        return _imagej_metadata(tf)
    out: dict = {}
    desc = tf.pages[0].description or ""
    m = re.search(r'"pixel_size_um":\s*([0-9.eE+-]+)', desc)
    if m:
        out["pixel_size_um"] = float(m.group(1))
    return out


def _series_axes(axes: str, shape: tuple[int, ...]) -> str:
    axes = axes.upper().replace("I", "T").replace("Q", "T").replace("S", "C")
    if len(axes) == len(shape) and axes.endswith("YX"):
        return axes
    return {2: "YX", 3: "TYX", 4: "TZYX", 5: "TZCYX"}.get(len(shape), "YX")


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
