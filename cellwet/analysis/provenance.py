"""What the analysis commands add to run.json so that a result can be traced and repeated: the
versions of the libraries the numbers depend on, the command line, and the sha256 of every input
file (a folder of frames: each image file in it)."""

from __future__ import annotations

import hashlib
import shlex
import sys
from pathlib import Path

NOT_INSTALLED = "not installed"
# the extras whose packages are tools around cellwet, not libraries its numbers depend on
_TOOL_EXTRAS = ("test",)
_IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".npz", ".npy", ".czi", ".nd2", ".lif")
# TrackSettings fields that run.json records under the analysis config's names (linking.search_range_um,
# linking.memory_frames of ``analyze --config``), so that a recorded setting reads as the key that sets it
CONFIG_NAMES = {"max_step_um": "search_range_um", "gap_frames": "memory_frames"}


def _requirement_name(req: str) -> str:
    """The distribution name of a requirement string (``"numba>=0.59"``, ``'bioio; extra == "vendor"'``)."""
    import re

    return re.split(r"[\s;<>=!~\[(@]", req.strip(), maxsplit=1)[0]


def _declared_requirements() -> list[str]:
    """cellwet's declared requirements: the installed metadata's, else (a source tree run without
    installing) pyproject.toml's beside the package."""
    from importlib.metadata import PackageNotFoundError, requires

    try:
        reqs = requires("cellwet")
    except PackageNotFoundError:
        reqs = None
    if reqs is not None:
        return list(reqs)
    import tomllib

    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if not pyproject.is_file():
        return []
    project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
    out = list(project.get("dependencies", []))
    for extra, names in project.get("optional-dependencies", {}).items():
        out += [f'{n}; extra == "{extra}"' for n in names]
    return out


def libraries() -> tuple[str, ...]:
    """The libraries run.json records: every package cellwet declares (``dependencies`` and the
    optional extras, from ``importlib.metadata.requires("cellwet")``), the test tools left out;
    core first, in the declared order, each once."""
    core, extras = [], []
    for req in _declared_requirements():
        marker = req.split(";", 1)[1] if ";" in req else ""
        if any(f'extra == "{e}"' in marker or f"extra == '{e}'" in marker for e in _TOOL_EXTRAS):
            continue
        (extras if "extra" in marker else core).append(_requirement_name(req))
    seen: dict = {}
    for name in core + extras:
        seen.setdefault(name, None)
    return tuple(seen)


def library_versions() -> dict:
    """Installed version of each library of :func:`libraries` (the core dependencies and the
    extras: distributed, bioio, laptrack, cellpose, ...); ``"not installed"`` for one that is not."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in libraries():
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = NOT_INSTALLED
    if out.get("opencv-python-headless") == NOT_INSTALLED:
        try:  # another OpenCV wheel (opencv-python, a conda build) provides cv2
            import cv2

            out["opencv-python-headless"] = cv2.__version__
        except ImportError:
            pass
    return out


def settings_record(settings) -> dict:
    """What run.json records of the analysis settings (a ``TrackSettings``): its fields, the linking
    ones under the config's names (:data:`CONFIG_NAMES`: ``search_range_um``, ``memory_frames``)."""
    from dataclasses import asdict

    return {CONFIG_NAMES.get(k, k): v for k, v in asdict(settings).items()}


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
