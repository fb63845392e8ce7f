"""Cellpose as a segmenter (``--segmenter cellpose --cellpose-model PATH``; the optional extra
``cellwet[cellpose]``). No wheel ships Cellpose weights and cellwet never downloads any: the user
gives a weights file (a pretrained or own model). Without the package or the file the command
stops with one line saying which is missing."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from cellwet import CellwetError

CELLPOSE = "cellpose"


def check_cellpose(model_path: str | Path | None) -> str:
    """The resolved weights file for ``--segmenter cellpose``; refused in one line when no file is
    given, the file does not exist, or the cellpose package is not installed."""
    if model_path is None or not str(model_path).strip():
        raise CellwetError("--segmenter cellpose: needs --cellpose-model PATH, a Cellpose weights file "
                           "(none ships with cellpose's wheel and cellwet downloads none)")
    try:
        import cellpose.models  # noqa: F401
    except ImportError:
        raise CellwetError("--segmenter cellpose: the cellpose package is not installed (pip install "
                           "'cellwet[cellpose]')") from None
    p = Path(model_path)
    if not p.is_file():
        raise CellwetError(f"--cellpose-model {p}: weights file not found (give the path of a Cellpose "
                           "model file; cellwet downloads no weights)")
    return str(p.resolve())


@functools.lru_cache(maxsize=2)
def _model(path: str):
    from cellpose import models

    return models.CellposeModel(pretrained_model=path, gpu=False)


def cellpose_labels(image: np.ndarray, *, model_path: str, pixel_size_um: float,
                    cell_diameter_um: float) -> np.ndarray:
    """Instance labels (int32) of one 2D frame by the Cellpose model in ``model_path``, told the
    cell diameter in pixels (``cell_diameter_um / pixel_size_um``)."""
    from skimage.segmentation import relabel_sequential

    a = np.asarray(image, dtype=np.float32)
    out = _model(str(model_path)).eval(a, diameter=float(cell_diameter_um / pixel_size_um))
    masks = np.asarray(out[0] if isinstance(out, tuple) else out)
    if masks.shape != a.shape:
        raise CellwetError(f"cellpose returned labels of shape {masks.shape} for a frame of {a.shape}")
    return relabel_sequential(masks.astype(np.int32))[0]
