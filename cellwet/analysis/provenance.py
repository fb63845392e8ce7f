"""What the analysis commands add to run.json so that a result can be traced and repeated: the
versions of the libraries the numbers depend on, the command line, and the sha256 of every input
file (a folder of frames: each image file in it)."""

from __future__ import annotations

import hashlib
import shlex
import sys
from pathlib import Path

LIBRARIES = ("numpy", "scipy", "pandas", "scikit-image", "opencv-python-headless", "tifffile", "trackpy",
             "scikit-learn", "laptrack")
_IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".npz", ".npy", ".czi", ".nd2", ".lif")


def library_versions() -> dict:
    """Installed version of each library in :data:`LIBRARIES` (None when not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    if out.get("opencv-python-headless") is None:
        try:
            import cv2

            out["opencv-python-headless"] = cv2.__version__
        except ImportError:
            pass
    return out


_ARGV: dict = {"argv": None}


def set_command_line(argv) -> None:
    """Record the arguments the command line was given (``cellwet.cli.main`` calls this)."""
    _ARGV["argv"] = None if argv is None else [str(a) for a in argv]


def command_line() -> str:
    """The command line (``cellwet ARGS``, as recorded by :func:`set_command_line`, else this
    process's), quoted as a shell would need it."""
    args = _ARGV["argv"] if _ARGV["argv"] is not None else sys.argv[1:]
    return shlex.join(["cellwet"] + list(args))


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while b := fh.read(chunk):
            h.update(b)
    return h.hexdigest()


def input_hashes(paths) -> dict:
    """``{path: sha256}`` for each input file; a folder contributes each image file directly in it.
    Missing or ``None`` entries are skipped; each file is hashed once."""
    out: dict = {}
    for p in paths:
        if p is None:
            continue
        p = Path(p)
        files = (sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in _IMAGE_SUFFIXES)
                 if p.is_dir() else [p] if p.is_file() else [])
        for f in files:
            key = str(f.resolve())
            if key not in out:
                out[key] = sha256_file(f)
    return out


def run_record(inputs) -> dict:
    """The keys run.json of ``track`` / ``analyze`` / ``segment`` adds: ``libraries``,
    ``command_line``, ``input_sha256``."""
    return dict(libraries=library_versions(), command_line=command_line(), input_sha256=input_hashes(inputs))
