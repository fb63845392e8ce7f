"""Label images (instance masks): refused when saved in a lossy format, when they are the image
they label, when their pixels are not integers or their ids are out of range."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import tifffile_log

# TIFF compressions that lose data (a label image saved so has other ids at its edges)
LOSSY_COMPRESSIONS = ("JPEG", "OJPEG", "JPEG_99", "ALT_JPEG", "JPEG_LOSSY", "JPEG_2000_LOSSY", "JPEGXR_NDPI")


def lossy_format(path: str | Path) -> str | None:
    """The lossy format of an image file (a JPEG file, or a TIFF whose pages are JPEG-compressed),
    or None: a label image saved so holds ids that were never drawn (blended at every edge).

    Parameters
    ----------
    path : str or Path
        A file, or a folder of per-frame TIFFs (the first lossy one is named).

    Returns
    -------
    str or None
        What the lossy format is (``"JPEG"``, ``"JPEG-compressed TIFF"``), or None.
    """
    p = Path(path)
    if p.is_dir():
        for f in sorted(p.iterdir()):
            if f.suffix.lower() in (".tif", ".tiff") and not f.name.startswith("."):
                if lossy_format(f):
                    return f"{lossy_format(f)} ({f.name})"
        return None
    if p.suffix.lower() in (".jpg", ".jpeg", ".jpe", ".jfif"):
        return "JPEG"
    if p.suffix.lower() not in (".tif", ".tiff"):
        return None
    import tifffile

    try:
        with tifffile_log(), tifffile.TiffFile(p) as tf:
            name = getattr(tf.pages[0].compression, "name", str(tf.pages[0].compression))
    except Exception:  # not readable as TIFF: the reader says so in its own words
        return None
    return f"{name}-compressed TIFF" if name.upper() in LOSSY_COMPRESSIONS else None


def check_label_dtype(dtype, where: str | Path) -> None:
    """Refuse a label image whose pixels are not integers (float or boolean), naming ``where``."""
    if np.dtype(dtype).kind not in "iu":
        raise CellwetError(f"{where}: a {np.dtype(dtype)} image is not a label image; expected "
                           "integers (0 = background, one id per object)")


def check_label_ids(a: np.ndarray, where: str) -> None:
    """Refuse label ids below 0 or beyond uint32, naming ``where`` (the file and frame)."""
    if a.size and (int(a.min()) < 0 or int(a.max()) > np.iinfo(np.uint32).max):
        raise CellwetError(f"{where}: labels range {int(a.min())}..{int(a.max())}; "
                           "expected ids 0 (background) to 4294967295")


def check_label_file(path: str | Path, *, image: str | Path | None = None) -> None:
    """Refuse a label file saved in a lossy format (:func:`lossy_format`) or that is the image it
    labels (``image``), naming the file."""
    lossy = lossy_format(path)
    if lossy:
        raise CellwetError(f"{path}: a label image saved as {lossy}, a lossy format: its ids are blended "
                           "at every edge; expected a lossless file (TIFF without JPEG compression, PNG)")
    if image is not None and Path(image).exists() and Path(path).exists() and \
            os.path.samefile(path, image):
        raise CellwetError(f"{path}: the label image is the image itself ({image}); expected its "
                           "instance mask (0 = background, one id per object)")
