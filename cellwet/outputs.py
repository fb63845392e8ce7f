"""Output folders and atomic writes shared by every command.

Nothing a user owns is overwritten: an existing non-empty output folder is refused unless
``force`` is given, and each file is written to a temporary name and renamed into place, so a
crash never leaves a half-written result.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path
from typing import Any

from cellwet import CellwetError, __version__


def prepare_out_dir(path: str | os.PathLike, *, force: bool = False, resume: bool = False) -> Path:
    """Create ``path``; refuse a non-empty existing folder unless ``force`` (or ``resume``)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CellwetError(f"output {p}: exists and is not a folder")
    if p.exists() and any(p.iterdir()) and not (force or resume):
        raise CellwetError(f"output folder {p} is not empty; pass --force to overwrite it")
    p.mkdir(parents=True, exist_ok=True)
    return p


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_jsonable) + "\n")


def write_csv(path: str | os.PathLike, df) -> None:
    atomic_write_text(path, df.to_csv(index=False))


def markdown_table(df, columns: dict[str, str]) -> str:
    """A markdown table of ``df``: ``columns`` maps a header to a format string over a row's
    fields, e.g. ``{"speed (um/s)": "{speed_um_per_s:.4g}"}``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(f.format(**r.to_dict()) for f in columns.values()) + " |")
    return "\n".join(lines)


def save_figure(fig, path: str | os.PathLike, **kw) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **kw)
    atomic_write_bytes(path, buf.getvalue())


def provenance(**extra: Any) -> dict[str, Any]:
    """What every output records: cellwet version, Python and platform, plus the caller's keys."""
    import numpy

    d = {"cellwet_version": __version__, "python": platform.python_version(),
         "numpy": numpy.__version__, "platform": platform.platform()}
    d.update(extra)
    return d


def _jsonable(o: Any):
    import numpy as np

    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
