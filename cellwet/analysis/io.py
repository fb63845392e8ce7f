"""Reading microscopy: TIFF, OME-TIFF, ImageJ hyperstacks, MetaMorph, folders of per-frame TIFFs
and (with the extra ``cellwet[vendor]``) vendor formats; :func:`open_stack` chooses the reader
(:mod:`cellwet.analysis.readers`) and settles the physical metadata.

Frames are read lazily (one page at a time through one open file, or by a positioned read of one
plane where the data are contiguous and uncompressed), so a stack larger than memory is processed
with a peak of a few frames. Compressed TIFFs (LZW, zlib, zstd, JPEG, ...) are decoded by
``imagecodecs``.

How a file is read is stated, never guessed silently (docs/formats.md):

* axes come from the file's own metadata (tifffile's series: OME ``DimensionOrder`` in any of the
  six orders the schema allows, ImageJ, tifffile's shape); the stack's axes are always in the order
  T, Z, Y, X. An axis whose meaning the file does not state (a plain 3D TIFF) is the
  ``sequence_axis`` the caller asks for (time for ``track``, z for a z-stack); two such axes (a
  plain 4D TIFF) are refused, unless the caller asks for ``sequence_axis="TZ"`` (``track`` and
  ``segment``, which then need ``--z`` or ``--z-project``): time, then z, said in the stack's notes;
* channels (a C axis, or colour samples) are chosen by ``channel``; several different channels
  without one are refused; colour samples that are all equal (grey saved as RGB) are read as one;
* a file holding several series (positions) needs ``series``;
* the data are read in the file's byte order; a truncated or corrupt file is reported as such;
* pixel size and frame interval come from the metadata (OME ``PhysicalSizeX``, ``TimeIncrement``
  or per-plane ``DeltaT`` through ``ome-types``, converted with its units; ImageJ calibration and
  ``finterval``; MetaMorph calibration; bioio's sizes and time interval) or explicit arguments; a
  missing value is an error, a value given both ways that disagrees (by more than 1%) is an error
  too, never a silent choice; :attr:`Stack.pixel_size_source` and :attr:`Stack.frame_interval_source`
  record where each came from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import (Stack, check_finite_plane, check_positive_option,
                                           reconcile)
from cellwet.analysis.readers.folder import frame_files, open_folder
from cellwet.analysis.readers.labels import (LOSSY_COMPRESSIONS, check_label_dtype, check_label_file,
                                             check_label_ids, lossy_format)
from cellwet.analysis.readers.tiff import PLAIN_4D_NOTE, open_tiff, write_ome_tiff
from cellwet.analysis.readers.vendor import VENDOR_SUFFIXES, open_with_bioio

__all__ = ["LOSSY_COMPRESSIONS", "PLAIN_4D_NOTE", "VENDOR_SUFFIXES", "Stack", "check_finite_plane",
           "check_label_dtype", "check_label_file", "check_label_ids", "check_positive_option",
           "frame_files", "lossy_format", "open_stack", "open_with_bioio", "reconcile", "write_ome_tiff"]


def open_stack(path: str | Path, *, pixel_size_um: float | None = None,
               frame_interval_s: float | None = None, require_time: bool = False,
               require_pixel: bool = True, channel: int | None = None, series: int | None = None,
               sequence_axis: str = "T") -> Stack:
    """Open a stack lazily and settle its axes, channel, series and physical metadata.

    Parameters
    ----------
    path : str or Path
        A TIFF (OME, ImageJ, MetaMorph, LSM, plain), a folder of per-frame TIFFs, or a vendor file
        (:data:`VENDOR_SUFFIXES`, through bioio).
    pixel_size_um, frame_interval_s : float, optional
        Values given by the caller; they supply what the metadata lack, and one that differs from
        the metadata by more than 1% is refused naming the file and both values.
    require_time : bool
        Refuse a stack of several frames without a frame interval.
    require_pixel : bool
        Refuse a stack without a pixel size.
    channel, series : int, optional
        Which channel and series to read (refused when needed and absent).
    sequence_axis : {"T", "Z", "TZ"}
        What an axis the file does not name means (a plain 3D TIFF's first axis); "TZ" reads it as
        time and the two unnamed axes of a plain 4D array as time, then z (:data:`PLAIN_4D_NOTE` in
        the notes).

    Returns
    -------
    Stack
        The stack (close it, or use it as a context manager).
    """
    path = Path(path)
    if sequence_axis not in ("T", "Z", "TZ"):
        raise CellwetError(f"sequence_axis {sequence_axis!r}: expected T, Z or TZ")
    check_positive_option(pixel_size_um, "--pixel-size-um")
    check_positive_option(frame_interval_s, "--frame-interval-s")
    for v, n in ((channel, "--channel"), (series, "--series")):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0):
            raise CellwetError(f"{n}: expected an integer >= 0, got {v!r}")
    if not path.exists():
        raise CellwetError(f"{path}: no such file or folder")
    if path.is_dir():
        stack = open_folder(path, channel=channel, series=series)
    elif path.suffix.lower() in VENDOR_SUFFIXES:
        stack = open_with_bioio(path, channel=channel, series=series)
    else:
        stack = open_tiff(path, channel=channel, series=series, sequence_axis=sequence_axis)
    try:
        _settle_physical(stack, pixel_size_um, frame_interval_s, require_time=require_time,
                         require_pixel=require_pixel)
    except BaseException:
        stack.close()
        raise
    return stack


def _settle_physical(stack: Stack, pixel_size_um, frame_interval_s, *, require_time, require_pixel):
    """Reconcile the stack's metadata with the given values (:func:`reconcile`), record the
    sources, and refuse a missing pixel size or frame interval that is required."""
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
