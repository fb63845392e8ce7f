"""Vendor formats (Zeiss CZI, Nikon ND2, Leica LIF, Olympus OIB/OIR/VSI, Imaris IMS) through bioio
and its plugin, the optional extra ``cellwet[vendor]``. This module imports without bioio; opening
such a file without it is refused in one line naming the extra."""

from __future__ import annotations

import datetime
import warnings
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import Stack, check_square, exc_line, positive, tifffile_log

VENDOR_SUFFIXES = {".czi": ("Zeiss CZI", "bioio-czi"), ".nd2": ("Nikon ND2", "bioio-nd2"),
                   ".lif": ("Leica LIF", "bioio-lif"), ".oib": ("Olympus OIB", "bioio-bioformats"),
                   ".oir": ("Olympus OIR", "bioio-bioformats"), ".vsi": ("Olympus VSI", "bioio-bioformats"),
                   ".ims": ("Imaris IMS", "bioio-imaris")}


def check_vendor_extra(path: Path) -> None:
    """Refuse a vendor file when the optional extra is missing (one line naming it)."""
    name, plugin = VENDOR_SUFFIXES[path.suffix.lower()]
    try:
        import bioio  # noqa: F401
    except ImportError:
        raise CellwetError(f"{path}: {name} files need the optional extra 'vendor' "
                           f"(pip install 'cellwet[vendor]': bioio and {plugin}); or convert the "
                           "file to OME-TIFF (e.g. with Fiji's Bio-Formats)") from None


class BioioPlanes:
    """Planes of one scene through a ``bioio.BioImage``."""

    def __init__(self, img, path: Path, *, sample_axis: bool, channel: int):
        self.img, self.path, self.sample_axis, self.channel = img, path, sample_axis, channel

    def plane(self, t: int, z: int) -> np.ndarray:
        """The plane of frame ``t``, z slice ``z`` and the chosen channel (or colour sample)."""
        try:
            if self.sample_axis:
                a = self.img.get_image_data("YXS", T=t, Z=z, C=0)
                return np.asarray(a[..., self.channel])
            return np.asarray(self.img.get_image_data("YX", T=t, C=self.channel, Z=z))
        except Exception as exc:
            raise CellwetError(f"{self.path}, frame {t}: bioio cannot read the plane ({exc_line(exc)})") from None

    def close(self) -> None:
        """Drop the image."""
        self.img = None


def seconds(v) -> float | None:
    """A time interval that states its unit, in s: a :class:`datetime.timedelta` or a pint
    quantity; None for anything else (a bare number's unit is not known)."""
    try:
        if isinstance(v, datetime.timedelta):
            return positive(v.total_seconds())
        if hasattr(v, "to") and hasattr(v, "magnitude"):
            return positive(v.to("s").magnitude)
    except Exception:
        return None
    return None


def _attr(obj, name: str):
    """``obj.name``, or None when reading it fails (a plugin without that metadata)."""
    try:
        return getattr(obj, name, None)
    except Exception:
        return None


def bioio_frame_interval(img, *, source: str) -> tuple[float | None, str | None]:
    """The frame interval (s) of a ``bioio.BioImage``'s current scene and where it came from.

    Tried in order: ``time_interval`` of the image or its reader (a ``timedelta`` or a pint
    quantity); ``scale.T`` (bioio's seconds; with ``dimension_properties.T.unit`` when the plugin
    states one); the OME metadata bioio converts the file's metadata to (``TimeIncrement``, per-plane
    ``DeltaT``, through :func:`cellwet.analysis.readers.ome.pixels_physical`).

    Returns
    -------
    tuple
        (seconds, source), or (None, None) when bioio reports none.
    """
    for where, holder in (("bioio time_interval", img), ("bioio time_interval", _attr(img, "reader"))):
        v = _attr(holder, "time_interval") if holder is not None else None
        s = seconds(v)
        if s is None and v is not None and hasattr(v, "T"):  # an older TimeInterval(T=...) tuple
            s = seconds(v.T)
        if s is not None:
            return s, where
    t = positive(_attr(_attr(img, "scale"), "T"))
    if t is not None:
        unit = _attr(_attr(_attr(img, "dimension_properties"), "T"), "unit")
        if unit is None:
            return t, "bioio scale.T"
        s = seconds(t * unit) if hasattr(unit, "dimensionality") else None
        if s is not None:
            return s, "bioio scale.T"
    ome = _attr(img, "ome_metadata")
    images = _attr(ome, "images")
    if images:
        from cellwet.analysis.readers.ome import pixels_physical

        idx = int(_attr(img, "current_scene_index") or 0)
        pix = _attr(images[idx if idx < len(images) else 0], "pixels")
        if pix is not None:
            m = pixels_physical(pix, source=source)
            if "frame_interval_s" in m:
                return m["frame_interval_s"], f"bioio {m['frame_interval_source']}"
    return None, None


def open_with_bioio(path: Path, *, channel: int | None = None, series: int | None = None) -> Stack:
    """Read a vendor file (CZI, ND2, LIF, ...) through bioio and its plugin.

    Axes T, C, Z, Y, X (and S, colour samples) come from bioio, channels and scenes are chosen as
    for a TIFF (``channel``, ``series``), and the pixel size (``physical_pixel_sizes``, um) and
    frame interval (:func:`bioio_frame_interval`) it reports go through cellwet's own checks
    (square pixels, reconciliation with given values), their sources recorded.

    Parameters
    ----------
    path : Path
        The file.
    channel, series : int or None
        The channel (or colour sample) and scene to read.

    Returns
    -------
    Stack
        The stack, axes in the order T, Z, Y, X.
    """
    path = Path(path)
    if path.suffix.lower() in VENDOR_SUFFIXES:
        check_vendor_extra(path)
    from bioio import BioImage

    name = VENDOR_SUFFIXES.get(path.suffix.lower(), (path.suffix, "a bioio plugin for it"))
    try:
        with tifffile_log("bioio"), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # plugins' own deprecations
            img = BioImage(path)
            scenes = list(img.scenes)
    except Exception as exc:
        raise CellwetError(f"{path}: bioio cannot read it ({exc_line(exc)[:160]}); is "
                           f"{name[1]} installed?") from None
    if series is None and len(scenes) > 1:
        raise CellwetError(f"{path}: holds {len(scenes)} scenes (series); pass --series "
                           f"0..{len(scenes) - 1}")
    si = series or 0
    if si >= len(scenes):
        raise CellwetError(f"{path}: --series {si}: the file holds {len(scenes)} scenes "
                           f"(0..{len(scenes) - 1})")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            img.set_scene(scenes[si])
            dims = {a: int(n) for a, n in zip(img.dims.order, img.shape)}
            sizes = img.physical_pixel_sizes
            interval, interval_source = bioio_frame_interval(img, source=str(path))
    except CellwetError:
        raise
    except Exception as exc:
        raise CellwetError(f"{path}: bioio cannot read scene {si} ({exc_line(exc)})") from None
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
    px, py = positive(getattr(sizes, "X", None)), positive(getattr(sizes, "Y", None))
    st = Stack(path, axes, shape, np.dtype(img.dtype), px, interval, positive(getattr(sizes, "Z", None)),
               "bioio physical_pixel_sizes" if px else None, interval_source,
               channel=channel if n_ch > 1 else None, n_channels=n_ch, series=si,
               _reader=BioioPlanes(img, path, sample_axis=sample_axis, channel=channel or 0))
    plugin = type(_attr(img, "reader")).__module__.split(".")[0]
    st.notes.append(f"read through bioio ({plugin})")
    check_square(st, {"pixel_size_y_um": py})
    return st
