"""What every reader shares: the :class:`Stack` it returns, one-line errors naming the file, and
the checks of options, values and metadata that every command applies to what it reads."""

from __future__ import annotations

import logging
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from cellwet import CellwetError

# what tifffile logs for a truncated or corrupt file
CORRUPT_HINTS = ("invalid page offset", "invalid value offset", "corrupted", "failed to reshape",
                 "truncated", "invalid tag", "unexpected end", "not enough")


class PlaneReader(Protocol):
    """What a :class:`Stack` reads its planes through (one per kind of file)."""

    def plane(self, t: int, z: int) -> np.ndarray:
        """The 2D plane of frame ``t`` and z slice ``z`` (may be a view into a buffer)."""

    def close(self) -> None:
        """Release the file it holds open (idempotent)."""


@dataclass
class Stack:
    """A lazily read image stack of one channel: ``frame(t, z=0)`` returns one 2D array.

    ``axes`` and ``shape`` describe the data as read, always in the order time, z, plane (the
    channel axis removed: ``channel`` says which was taken), e.g. ``"TYX"``, ``"TZYX"``, ``"ZYX"``,
    ``"YX"``, whatever order the file stores them in. Use as a context manager (or call
    :meth:`close`) to close the file it keeps open."""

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
    _reader: PlaneReader | None = None

    @property
    def n_frames(self) -> int:
        """The number of time points (1 without a T axis)."""
        return self.shape[self.axes.index("T")] if "T" in self.axes else 1

    @property
    def n_slices(self) -> int:
        """The number of z slices (1 without a Z axis)."""
        return self.shape[self.axes.index("Z")] if "Z" in self.axes else 1

    @property
    def frame_shape(self) -> tuple[int, int]:
        """(rows, columns) of one plane."""
        return self.shape[-2], self.shape[-1]

    def frame(self, t: int = 0, z: int = 0) -> np.ndarray:
        """One 2D plane, as a new array in native byte order (never a view into the file).

        Parameters
        ----------
        t, z : int
            The time point and z slice (0-based); out of range is refused naming the file.
        """
        for name, v, n in (("frame", t, self.n_frames), ("z slice", z, self.n_slices)):
            if not 0 <= v < n:
                raise CellwetError(f"{self.path}: {name} {v} out of range 0..{n - 1}")
        a = self._reader.plane(t, z)
        return np.ascontiguousarray(a).astype(a.dtype.newbyteorder("="), copy=True)

    def frames(self, z: int = 0):
        """The frames of z slice ``z`` in time order (a generator)."""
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
        """Close the file the stack keeps open (idempotent)."""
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


def exc_line(exc: BaseException) -> str:
    """A third-party exception as one line: its type and the first line of its message."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


@contextmanager
def tifffile_log(name: str = "tifffile"):
    """Collect what tifffile (or the logger ``name``) logs (tifffile reports truncated and corrupt
    files there) instead of letting it reach the user's terminal as extra lines.

    Yields
    ------
    list of str
        The messages logged at WARNING or above while the block runs.
    """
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


def corrupt_in_log(log: list[str]) -> bool:
    """Whether tifffile's log (:func:`tifffile_log`) reports a truncated or corrupt file."""
    return bool(log) and any(h in " ".join(log).lower() for h in CORRUPT_HINTS)


def positive(v) -> float | None:
    """``v`` as a float when it is a finite positive number, else None."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) and f > 0 else None


def check_positive_option(v, name: str) -> None:
    """Refuse ``v`` (unless None) when it is not a finite positive number, naming the option."""
    if v is None:
        return
    try:
        ok = math.isfinite(float(v)) and float(v) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CellwetError(f"{name}: expected a finite positive number, got {v!r}")


def reconcile(name: str, from_file: float | None, given: float | None, source: str) -> float | None:
    """One value from metadata and/or an explicit argument; disagreement is an error.

    Parameters
    ----------
    name : str
        What the value is, with its unit (``"pixel size (um)"``).
    from_file, given : float or None
        The value the file's metadata hold and the value given (an option, a manifest column).
    source : str
        The file and the metadata field, named in the error.

    Returns
    -------
    float or None
        ``given`` when both are there and agree within 1%, else whichever is there.
    """
    if from_file is not None and given is not None:
        if abs(from_file - given) > 0.01 * abs(given):
            raise CellwetError(f"{source}: {name} is {from_file:g} in the file metadata but "
                               f"{given:g} was given; remove one or make them agree")
        return given
    return given if given is not None else from_file


def check_square(st: Stack, meta: dict) -> None:
    """Refuse pixels whose Y size (``meta["pixel_size_y_um"]``) is more than 1% from the X size."""
    y = meta.get("pixel_size_y_um")
    if st.pixel_size_um is not None and y is not None and abs(y - st.pixel_size_um) > 0.01 * st.pixel_size_um:
        raise CellwetError(f"{st.path}: pixels are not square ({st.pixel_size_um:g} x {y:g} um, "
                           f"{st.pixel_size_source}); cellwet needs square pixels")


# the validators every command applies to what it reads (track, segment, train-segmenter, contact)
def check_finite_plane(a: np.ndarray, where: str) -> None:
    """Refuse a float plane holding NaN or infinite values, or values beyond what float32
    arithmetic holds, naming ``where`` (the file and frame)."""
    if a.dtype.kind == "f":
        if not np.isfinite(a).all():
            n = int((~np.isfinite(a)).sum())
            raise CellwetError(f"{where}: {n} pixel(s) hold NaN or infinite values")
        if a.size and float(np.abs(a).max()) > 1e30:
            raise CellwetError(f"{where}: pixel values up to {float(np.abs(a).max()):.3g}, beyond what the "
                               "segmentation's float32 arithmetic holds (expected at most 1e30)")
