"""Folders of per-frame TIFFs: one 2D frame per file, in natural order (``t2`` before ``t10``);
the pixel size and frame interval come from the first file's metadata."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.analysis.readers.base import Stack, check_square, corrupt_in_log, exc_line, tifffile_log
from cellwet.analysis.readers.tiff import check_page_bounds, file_meta

_NUM = re.compile(r"(\d+)")


def frame_files(folder: Path) -> list[Path]:
    """The per-frame TIFFs of a folder in natural order (``t2`` before ``t10``). A folder whose
    order is ambiguous is refused: names of different patterns, more than one varying number
    (``s1_t1, s2_t1``: positions and times), or two names with the same number (``t01``, ``t1``).

    Parameters
    ----------
    folder : Path
        The folder (hidden files and files other than ``.tif``/``.tiff`` are ignored).

    Returns
    -------
    list of Path
        The frame files, frame 0 first.
    """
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


def read_plain(path: Path, expected_shape=None) -> np.ndarray:
    """The one 2D frame of a TIFF (read whole), refused naming the file when it is not one 2D frame
    of ``expected_shape``, truncated or corrupt."""
    import tifffile

    with tifffile_log() as log:
        try:
            a = tifffile.imread(path)
        except Exception as exc:  # tifffile raises several types for corrupt files
            raise CellwetError(f"{path}: cannot read as TIFF ({exc_line(exc)})") from None
    if corrupt_in_log(log):
        raise CellwetError(f"{path}: file is truncated or corrupt (tifffile: {log[0]})")
    if a.ndim != 2:
        raise CellwetError(f"{path}: expected one 2D frame per file, got shape {a.shape}")
    if expected_shape is not None and tuple(a.shape) != tuple(expected_shape):
        raise CellwetError(f"{path}: frame of size {a.shape}, the folder's first frame is "
                           f"{tuple(expected_shape)}")
    return a


class FolderPlanes:
    """Reads frame ``t`` from the ``t``-th file of a folder (one file open at a time)."""

    def __init__(self, files: list[Path], frame_shape: tuple[int, int]):
        self.files, self.frame_shape = files, frame_shape

    def plane(self, t: int, z: int) -> np.ndarray:
        """The frame of file ``t`` (``z`` is always 0)."""
        return read_plain(self.files[t], self.frame_shape)

    def close(self) -> None:
        """Nothing is kept open."""


def open_folder(path: Path, *, channel: int | None, series: int | None) -> Stack:
    """Open a folder of per-frame TIFFs as a T x Y x X stack (:func:`frame_files`); every file
    must hold one 2D frame of the first file's size and pixel type.

    Parameters
    ----------
    path : Path
        The folder.
    channel, series : int or None
        Only None or 0: a folder's frames hold one channel and one series.

    Returns
    -------
    Stack
        Axes ``TYX``, the metadata of the first file.
    """
    import tifffile

    if series not in (None, 0):
        raise CellwetError(f"{path}: --series {series}: a folder of frames holds one series")
    if channel not in (None, 0):
        raise CellwetError(f"{path}: --channel {channel}: the folder's frames hold one channel each")
    files = frame_files(path)
    shape0 = dtype0 = None
    meta: dict = {}
    for i, f in enumerate(files):
        with tifffile_log() as log:
            try:
                with tifffile.TiffFile(f) as tf:
                    if len(tf.pages) != 1 or len(tf.series[0].shape) != 2:
                        raise CellwetError(f"{f}: expected one 2D frame per file in a folder of "
                                           f"frames, got shape {tuple(tf.series[0].shape)}")
                    page = tf.pages[0]
                    shp, dt = tuple(page.shape), np.dtype(page.dtype)
                    check_page_bounds(f, tf, [page])
                    if i == 0:
                        meta = file_meta(tf, 0, str(f))
            except CellwetError:
                raise
            except Exception as exc:
                raise CellwetError(f"{f}: cannot read as TIFF ({exc_line(exc)})") from None
        if corrupt_in_log(log):
            raise CellwetError(f"{f}: file is truncated or corrupt (tifffile: {log[0]})")
        if i == 0:
            shape0, dtype0 = shp, dt
        elif shp != shape0 or dt != dtype0:
            raise CellwetError(f"{f}: frame {i} is {shp[0]}x{shp[1]} {dt}, the folder's first frame "
                               f"({files[0].name}) is {shape0[0]}x{shape0[1]} {dtype0}; a folder must "
                               "hold frames of one size and type")
    st = Stack(path, "TYX", (len(files),) + shape0, dtype0, meta.get("pixel_size_um"),
               meta.get("frame_interval_s"), None, meta.get("pixel_size_source"),
               meta.get("frame_interval_source"), _reader=FolderPlanes(files, shape0))
    st.notes.append(f"{len(files)} frame files in natural order: {files[0].name} ... {files[-1].name}")
    check_square(st, meta)
    return st
