"""Output folders and atomic writes shared by every command.

Nothing a user owns is overwritten or mixed:

* an output folder is claimed exclusively: an ``flock`` on a lock file beside its real path
  (``.NAME.cellwet.lock``) refuses a second cellwet process writing the same folder at the same
  time, and is freed by the kernel when its holder ends, however it ends;
* :class:`OutDir` writes a command's outputs into a temporary sibling folder and moves it into
  place at the end, so a failed run leaves nothing behind and ``--force`` replaces a previous
  cellwet folder as a whole (never mixing old and new files); a folder holding files cellwet did
  not write is refused even with ``--force``;
* each file is written to a temporary name and renamed into place (a crash never leaves a
  half-written file), with the mode an ordinary ``open`` would give (``0666 & ~umask``);
* JSON is strict: non-finite numbers are written as ``null``.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import functools
import json
import logging
import math
import os
import platform
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

from cellwet import CellwetError, __version__

MARKER = ".cellwet-out.json"  # written into every folder an OutDir commits
# names earlier cellwet releases wrote (a folder holding only these may be replaced by --force)
# a folder's entries that are neither cellwet's outputs nor a user's files: the record of the run and
# the file a macOS Finder leaves in every folder it opens
IGNORABLE = frozenset({MARKER, ".DS_Store"})
KNOWN_OUTPUTS = {
    "summary.json", "timeseries.csv", "fields.npz", "shape.png", "checkpoint.npz",
    "fields_at_stop.npz", "shape_at_stop.png", "tracks.csv", "tracks.xml", "labels.tif", "cells.csv",
    "run.json", "contact.csv", "outlines.csv", "conditions.csv", "days.csv", "stats.csv",
    "report.md", "zprofiles.csv", "compare.csv", "compare.png", "theory_check.csv",
    "theory_check.png", "claims.json", "claims.md", "timings.csv", "theory_vs_simulation.csv",
    "theory_vs_simulation.png", "figures", "cache", "REPORT.md", "images", "truth", "manifest.csv",
    "experiment", "analysis", "model", "compare", "analysis_vs_truth.csv", "speed_vs_height.png",
    "superplot.png", "speed_vs_gradient.png", "area_ratio.png", "qc_tracks.png", MARKER,
}


# ------------------------------------------------------------------------------------ modes
def _umask() -> int:
    try:  # Linux: thread-safe
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def file_mode() -> int:
    """The mode ``open(path, "w")`` would create: 0666 less the umask."""
    return 0o666 & ~_umask()


def dir_mode() -> int:
    return 0o777 & ~_umask()


# ------------------------------------------------------------------------------------ writes
def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, file_mode())  # mkstemp makes 0600: honour the umask like open() does
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def strict_json_value(o: Any) -> Any:
    """``o`` with every non-finite float (NaN, +-inf, also numpy's) replaced by None and numpy
    scalars and arrays made plain, so that the result is valid JSON."""
    import numpy as np

    if isinstance(o, dict):
        return {str(k) if not isinstance(k, str) else k: strict_json_value(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [strict_json_value(v) for v in o]
    if isinstance(o, np.ndarray):
        return strict_json_value(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, Path):
        return str(o)
    return o


def json_text(obj: Any) -> str:
    """Strict JSON text: ``allow_nan=False`` after :func:`strict_json_value`."""
    return json.dumps(strict_json_value(obj), indent=2, sort_keys=False, default=_jsonable,
                      allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json_text(obj))


def write_csv(path: str | os.PathLike, df) -> None:
    """Write ``df`` (a DataFrame, or a Series) as CSV, atomically; a DataFrame's float column's
    negative zero is written as ``0.0`` (a ``-0.0`` reads as a sign the value does not have, e.g. a
    static cap's zero front stress); ``df`` itself is not changed."""
    floats = [i for i, t in enumerate(df.dtypes) if t.kind == "f"] if hasattr(df, "columns") else []
    if floats:
        df = df.copy()
        for i in floats:  # + 0.0 changes -0.0 alone (NaN and every other value stay as they are)
            df.isetitem(i, df.iloc[:, i] + 0.0)
    atomic_write_text(path, df.to_csv(index=False))


def read_table(path: str | os.PathLike, *, what: str, required: list[str] | tuple[str, ...] = ()):
    """Read a CSV a user gave (or a previous command wrote): one-line errors naming the file for a
    missing, empty, undecodable or malformed file and for missing columns."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise CellwetError(f"{what} {p}: not found")
    try:
        df = pd.read_csv(p, encoding="utf-8-sig")  # a BOM (Excel's "CSV UTF-8") is not a column name
    except pd.errors.EmptyDataError:
        raise CellwetError(f"{what} {p}: the file is empty (expected a CSV with a header row)") from None
    except UnicodeDecodeError:
        raise CellwetError(f"{what} {p}: not a text CSV file (cannot decode it as UTF-8)") from None
    except (pd.errors.ParserError, ValueError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CellwetError(f"{what} {p}: not a readable CSV ({msg})") from None
    _refuse_repeated_columns(p, what)
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in required if c not in df.columns]
    if missing:
        hint = ""
        if len(df.columns) == 1 and any(d in str(df.columns[0]) for d in ";\t"):
            hint = " (the file looks ';'- or tab-separated; cellwet reads comma-separated CSV)"
        raise CellwetError(f"{what} {p}: missing column(s) {', '.join(missing)}{hint}")
    return df


def _refuse_repeated_columns(p: Path, what: str) -> None:
    """Refuse a header that names a column twice: pandas reads the second as ``NAME.1`` and the
    first wins silently (a table whose ``cell_id`` was renamed to a speed column read the ids as
    speeds). Empty names (trailing commas) are pandas' "Unnamed: N", not a clash."""
    import csv

    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            header = [h.strip() for h in next(csv.reader(fh), [])]
    except (OSError, UnicodeDecodeError, csv.Error):
        return  # pandas has read the file: its header is what pandas saw
    for i, c in enumerate(header):
        if c and c in header[:i]:
            raise CellwetError(f"{what} {p}: column {c!r} appears twice in the header (columns "
                               f"{header.index(c) + 1} and {i + 1}); expected each column once")


def is_blank(v) -> bool:
    """Whether a table cell holds no value: None, NaN or text of spaces only."""
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v.strip())


# ------------------------------------------------------------------------------------ claims
# lock -> [its open descriptor (holding the flock), claims by this process (nested claims of one
# folder)]
_HELD_LOCKS: dict[Path, list[int]] = {}
# file systems without flock (some network mounts): the claim is then taken without exclusion
_NO_LOCKING = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL}
# the claims taken there, without exclusion (a staging folder beside one is never taken for stale
# unless its owner file says so)
_UNLOCKED: set[Path] = set()


def _lock_path(p: Path) -> Path:
    """The lock of an output folder: ``.NAME.cellwet.lock`` beside the folder's real path, every
    symbolic link on the way (the parent's, or the folder's own) and every ``..`` resolved, so
    that all spellings of one folder share one lock."""
    real = Path(os.path.realpath(p))
    return real.parent / f".{real.name}.cellwet.lock"


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except OSError:
        return False


def claim(path: str | os.PathLike) -> Path:
    """Claim ``path`` (an output folder) for this process: an exclusive ``flock`` on a lock file
    beside it, held until :func:`release` (or the process's end; the kernel frees the lock of a
    process that died, so a crashed run never blocks the folder). A second claim while the first
    holder runs is refused with one line naming the holder. Nested claims of one folder by one
    process are counted."""
    p = Path(path).absolute()
    if not p.parent.is_dir():
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CellwetError(f"output {p}: cannot create its parent folder ({exc.strerror})") from None
    lock = _lock_path(p)
    held = _HELD_LOCKS.get(lock)
    if held is not None:
        held[1] += 1
        return lock
    for _ in range(20):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise CellwetError(f"output {p}: cannot create the lock {lock} ({exc.strerror})") from None
        exclusive = True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            exclusive = False
            if exc.errno not in _NO_LOCKING:
                holder = _read_lock(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    who = (f"process {holder.get('pid')} on {holder.get('host')}, since "
                           f"{time.strftime('%H:%M:%S', time.localtime(holder.get('since', 0)))}"
                           if holder else "another process")
                    raise CellwetError(f"output folder {p}: in use by another cellwet run ({who}); wait "
                                       "for it to finish or choose another --out") from None
                raise CellwetError(f"output {p}: cannot lock {lock} ({exc.strerror})") from None
        # the holder this process waited for may have removed the file before it was locked here:
        # only the file that is at the path counts
        if not _same_file(fd, lock):
            os.close(fd)
            continue
        info = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()})
        os.ftruncate(fd, 0)
        os.pwrite(fd, info.encode(), 0)
        _HELD_LOCKS[lock] = [fd, 1]
        if not exclusive:
            _UNLOCKED.add(lock)
        return lock
    raise CellwetError(f"output folder {p}: cannot claim it ({lock} keeps being replaced)")


def _read_lock(fd: int) -> dict | None:
    try:
        d = json.loads(os.pread(fd, 4096, 0).decode())
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


def _drop_lock(lock: Path, fd: int) -> None:
    """Remove the lock file (if it is still this claim's) while holding it, then let go."""
    try:
        if _same_file(fd, lock):
            lock.unlink()
    except OSError:
        pass
    finally:
        os.close(fd)


def release(path: str | os.PathLike) -> None:
    """Release one claim of ``path`` by this process (the last one frees the folder)."""
    _release_lock(_lock_path(Path(path).absolute()))


def release_lock(lock: Path) -> None:
    """Release one claim by the lock :func:`claim` returned (the folder may have been renamed or
    replaced since: the lock is what was claimed)."""
    _release_lock(lock)


def _release_lock(lock: Path) -> None:
    """:func:`release_lock`."""
    held = _HELD_LOCKS.get(lock)
    if held is None:
        return
    held[1] -= 1
    if held[1] > 0:
        return
    del _HELD_LOCKS[lock]
    _UNLOCKED.discard(lock)
    _drop_lock(lock, held[0])


@atexit.register
def _release_all() -> None:
    for lock, (fd, _) in list(_HELD_LOCKS.items()):
        _drop_lock(lock, fd)
    _HELD_LOCKS.clear()


# ------------------------------------------------------------------------------------ staging
# every staging folder (``.NAME.cellwet-tmp-*``, and ``.NAME.cellwet-old-*`` that holds previous
# results while they are replaced) records its owner: pid, host, the process's start and the boot,
# so that one left by a process that died (SIGKILL, a crash, a reboot) is known for stale
OWNER_FILE = ".cellwet-owner.json"
_STAGING_KINDS = (".cellwet-tmp-", ".cellwet-old-")
_ACTIVE_STAGING: set[Path] = set()  # this process's staging folders in use
log = logging.getLogger(__name__)


def _process_start(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks after boot, Linux), to tell a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def owner_record(**extra: Any) -> dict:
    """This process as the owner of a staging folder."""
    pid = os.getpid()
    return {"pid": pid, "host": socket.gethostname(), "since": time.time(), "start": _process_start(pid),
            "boot": _boot_id(), **extra}


def _write_owner(folder: Path, **extra: Any) -> None:
    atomic_write_text(folder / OWNER_FILE, json.dumps(owner_record(**extra)) + "\n")


def _read_owner(folder: Path) -> dict | None:
    try:
        d = json.loads((folder / OWNER_FILE).read_text())
        return d if isinstance(d, dict) and isinstance(d.get("pid"), int) else None
    except (OSError, ValueError):
        return None


def _owner_state(folder: Path, owner: dict | None, *, exclusive: bool) -> str:
    """``"dead"``, ``"alive"`` or ``"elsewhere"`` (another host: it cannot be checked from here).
    A folder without an owner file (an earlier release's, or one whose owner died before writing
    it) is stale when this process holds the folder's lock with exclusion: its writer would."""
    if owner is None:
        return "dead" if exclusive else "alive"
    if owner.get("host") != socket.gethostname():
        return "elsewhere"
    boot = _boot_id()
    if owner.get("boot") and boot and owner["boot"] != boot:
        return "dead"  # written before a reboot
    pid = owner["pid"]
    if pid == os.getpid():
        return "alive" if folder.absolute() in _ACTIVE_STAGING else "dead"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return "dead"
    except OSError:  # EPERM: a process of another user has that pid
        pass
    start = _process_start(pid)
    if owner.get("start") and start and owner["start"] != start:
        return "dead"  # the pid was reused
    return "alive"


def _staging_beside(p: Path) -> list[Path]:
    """The staging folders of output folder ``p``: ``.NAME.cellwet-tmp-XXXX`` and ``-old-`` beside it."""
    parent = p.absolute().parent
    found = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return []
    for e in entries:
        for kind in _STAGING_KINDS:
            head = f".{p.name}{kind}"
            if e.name.startswith(head) and "." not in e.name[len(head):] and e.is_dir() and not e.is_symlink():
                found.append(e)
    return sorted(found)


def _describe(owner: dict | None) -> str:
    if owner is None:
        return "no owner recorded"
    since = owner.get("since")
    when = f", started {time.strftime('%Y-%m-%d %H:%M', time.localtime(since))}" if isinstance(
        since, (int, float)) else ""
    return f"process {owner.get('pid')} on {owner.get('host')}{when}"


def tidy_staging(p: Path, *, lock: Path, keep: tuple[str, ...] = ()) -> list[Path]:
    """Clean the staging folders that processes which died left beside output folder ``p`` (the
    caller holds ``p``'s claim ``lock``), one log line each: a replacement cut short between its
    two renames is undone (``p`` is restored from ``.NAME.cellwet-old-*``), the rest is removed.
    Those holding a file named in ``keep`` (a checkpoint to resume from) are kept and returned,
    newest last, when they record their owner (one that does not, an earlier release's, is left
    alone: what it holds is never taken for this run's); folders of live processes, or of another
    host, are left alone."""
    exclusive = lock in _HELD_LOCKS and lock not in _UNLOCKED
    kept = []
    for d in _staging_beside(p):
        owner = _read_owner(d)
        state = _owner_state(d, owner, exclusive=exclusive)
        if state == "elsewhere":
            log.warning("left %s alone: the staging folder of %s, which cannot be checked from here",
                        d, _describe(owner))
            continue
        if state != "dead":
            continue
        if ".cellwet-old-" in d.name and (d / p.name).is_dir() and not p.exists():
            os.rename(d / p.name, p)
            log.warning("restored %s from %s, where a replacement by %s (no longer running) had left "
                        "the previous results", p, d.name, _describe(owner))
        elif ".cellwet-tmp-" in d.name and any((d / k).is_file() for k in keep):
            if owner is None:  # whose run it was is unknown: never continued, never deleted by a resume
                log.warning("left %s alone: a staging folder that records no owner (an earlier release's, "
                            "or one whose run died before recording itself); what it holds is not "
                            "continued", d)
                continue
            kept.append(d)
            continue
        else:
            log.warning("removed %s, the staging folder of a cellwet run that did not finish (%s, no "
                        "longer running)", d, _describe(owner))
        shutil.rmtree(d, ignore_errors=True)
    return kept


# names an earlier release wrote that a user's own experiment folder may hold too: without the
# marker (which lists what cellwet wrote) they are not taken as cellwet's
_INPUT_LIKE = {"images", "truth", "experiment", "manifest.csv"}


def _foreign_entries(p: Path) -> list[str]:
    """Entries of an existing output folder that cellwet did not write.

    With the marker an :class:`OutDir` commits, every file it lists is cellwet's and anything else
    is foreign (a user's notes added to a results folder are never deleted by ``--force``).
    Without it (a folder of an earlier release), only the file names earlier releases wrote are
    cellwet's, never a folder of the input-like names (``images``, ``truth``, ...), which a user's
    experiment holds too."""
    names = [e.name for e in p.iterdir()]
    ignorable = IGNORABLE

    def leftover(n: str) -> bool:  # atomic writes' and staged folders' leftovers
        return n.startswith(".") and (n.endswith(".tmp") or ".cellwet-tmp-" in n)

    marker = p / MARKER
    if marker.is_file():
        try:
            listed = json.loads(marker.read_text()).get("files")
        except (OSError, ValueError, AttributeError):
            listed = None
        if isinstance(listed, list):
            own = {Path(f).parts[0] for f in listed if isinstance(f, str) and f}
            return sorted(n for n in names if n not in own and n not in ignorable and not leftover(n))
    return sorted(n for n in names if (n not in KNOWN_OUTPUTS or n in _INPUT_LIKE or not _of_its_kind(p / n))
                  and n not in ignorable and not leftover(n))


def _of_its_kind(entry: Path) -> bool:
    """Whether an entry named like one of :data:`KNOWN_OUTPUTS` is of the kind cellwet writes under
    that name: a plain file for a name with a suffix (``timeseries.csv``), a folder for one without
    (``figures``); a folder named ``checkpoint.npz`` is a user's. A link to a file counts as the
    file (replacing the folder removes the link, never what it points to); a linked folder does not."""
    return entry.is_file() if entry.suffix else (entry.is_dir() and not entry.is_symlink())


def refuse_entries_of_another_kind(out: str | os.PathLike, *, folders: tuple[str, ...] | list[str] = (),
                                   files: tuple[str, ...] | list[str] = ()) -> None:
    """Refuse, before anything is written, an output folder ``out`` (one a command writes in place)
    where an entry it writes is of the other kind: a file (or a dangling link) where it keeps a
    folder (``cache``), a folder where it writes a file (``s3.csv``); the run would otherwise fail
    part-way with an OS error naming a temporary file. ``folders`` and ``files`` are paths inside
    ``out``; the user's entry is left as it is. A link to a folder counts as the folder (the
    command writes inside it, never replaces it), a link to a file as the file (as
    :func:`_of_its_kind`)."""
    p = Path(out)
    for names, folder in ((folders, True), (files, False)):
        for n in names:
            e = p / n
            if os.path.lexists(e) and not (e.is_dir() if folder else e.is_file()):
                kind = "folder" if folder else "file"
                raise CellwetError(f"output {e}: exists and is not a {kind}; expected the {kind} cellwet "
                                   f"writes there (move it away, or choose another --out)")


def _require_path(path) -> None:
    if path is None or not str(path).strip():
        raise CellwetError("--out: expected an output folder, got an empty path")
    if Path(path).is_symlink():  # replacing it would replace the link, not the folder it names
        raise CellwetError(f"output {path}: a symbolic link; give the folder it points to "
                           f"({os.path.realpath(path)})")


def _check_target(p: Path, *, force: bool, resume: bool, adopt: tuple[str, ...] = ()) -> None:
    if p.exists() and not p.is_dir():
        raise CellwetError(f"output {p}: exists and is not a folder")
    if p.is_dir():
        try:
            entries = [e for e in p.iterdir() if e.name != MARKER]
        except OSError as exc:
            raise CellwetError(f"output folder {p}: cannot list it ({exc.strerror})") from None
        if entries and not (force or resume):
            raise CellwetError(f"output folder {p} is not empty; pass --force to replace its "
                               "cellwet outputs")
        if entries and resume and not force and not (p / MARKER).is_file():
            # every folder cellwet commits records itself; one that does not is an earlier release's
            # or a user's: a resume continues the files it adopts there (a checkpoint put there to be
            # continued) and replaces nothing else
            other = sorted(e.name for e in entries
                           if e.name not in IGNORABLE and not (e.name in adopt and _of_its_kind(e)))
            if other:
                raise CellwetError(f"output folder {p}: holds {', '.join(other[:3])}"
                                   f"{', ...' if len(other) > 3 else ''} and no record of a cellwet run "
                                   f"({MARKER}); --resume replaces only what a cellwet run wrote: pass "
                                   "--force to replace its cellwet outputs, or choose another --out")
        if entries and (force or resume):
            # a resumed run's outputs replace the folder as a whole too, when they are committed
            foreign = _foreign_entries(p)
            if foreign:
                raise CellwetError(f"output folder {p}: holds {len(foreign)} file(s) cellwet did not "
                                   f"write ({', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''}); "
                                   f"{'--force' if force else '--resume'} replaces only cellwet output "
                                   "folders: choose another --out")


class ClaimedDir(type(Path())):
    """The folder :func:`prepare_out_dir` claimed: a :class:`~pathlib.Path` that, used as
    ``with prepare_out_dir(out) as outp:``, releases its claim when the block ends (however it
    ends). Used without ``with``, the claim lasts until :meth:`release_claim` or the process's
    end. A claim is released once, however many times it is asked to be (paths derived from it,
    ``outp / "x"``, hold none)."""

    _claim_lock: Path | None = None

    def __enter__(self) -> "ClaimedDir":
        return self

    def __exit__(self, etype, exc, tb) -> bool:
        self.release_claim()
        return False

    def release_claim(self) -> None:
        lock, self._claim_lock = self._claim_lock, None
        if lock is not None:
            _release_lock(lock)


def prepare_out_dir(path: str | os.PathLike, *, force: bool = False, resume: bool = False) -> ClaimedDir:
    """Claim ``path`` and create it, writing in place; refuse a non-empty existing folder unless
    ``force`` (or ``resume``). Used by the commands that resume from what a folder holds
    (caches, checkpoints) or nest other commands' folders; the others use :class:`OutDir`.
    ``with prepare_out_dir(...) as outp:`` releases the claim at the block's end (or decorate
    the caller with :func:`releases_out_dirs`)."""
    _require_path(path)
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CellwetError(f"output {p}: exists and is not a folder")
    with _claimed_for_setup(p, "cannot create it") as lock:
        tidy_staging(p, lock=lock)
        if p.is_dir() and not (force or resume) and any(e.name != MARKER for e in p.iterdir()):
            raise CellwetError(f"output folder {p} is not empty; pass --force to overwrite it")
        if p.is_dir() and resume and not force and not _written_by_cellwet(p):
            raise CellwetError(f"output folder {p} is not empty and holds no cellwet cache (cache/) nor run "
                               "record (run.json): there is nothing of cellwet's to continue there; pass "
                               "--force to overwrite it, or choose another --out")
        p.mkdir(parents=True, exist_ok=True)
    out = ClaimedDir(p)
    out._claim_lock = lock
    if _SCOPES:
        _SCOPES[-1].append(out)
    return out


def _written_by_cellwet(p: Path) -> bool:
    """Whether a folder a command continues in place is empty or one cellwet wrote: its ``cache``
    folder holds a sweep entry (a JSON record of a cellwet version: what a resume continues) or
    its ``run.json`` records a cellwet version (a finished run), so that a user's folder, a
    ``cache`` of the user's own among it, is never written over by a resume."""
    if not any(e.name not in IGNORABLE for e in p.iterdir()):
        return True
    cache = p / "cache"
    records = sorted(cache.glob("*.json"))[:1] if cache.is_dir() else []
    return any(_records_cellwet(f) for f in [*records, p / "run.json"])


def cellwet_record(f: Path) -> dict | None:
    """The JSON record in ``f`` where cellwet wrote it (an object with ``cellwet_version``); None
    where ``f`` is missing, unreadable, not JSON or another program's."""
    try:
        record = json.loads(f.read_text())
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    return record if isinstance(record, dict) and "cellwet_version" in record else None


def _records_cellwet(f: Path) -> bool:
    return cellwet_record(f) is not None


# the folders prepare_out_dir claimed inside each releases_out_dirs call, innermost last
_SCOPES: list[list[ClaimedDir]] = []


def releases_out_dirs(fn):
    """Decorator: the folders :func:`prepare_out_dir` claims during a call of ``fn`` are released
    when the call returns or raises (for the commands that write into a prepared folder over a
    whole function; a later call, or another process, can then claim them again)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        _SCOPES.append([])
        try:
            return fn(*args, **kwargs)
        finally:
            for out in reversed(_SCOPES.pop()):
                out.release_claim()

    return wrapper


@contextlib.contextmanager
def _claimed_for_setup(p: Path, oserror_what: str):
    """Claim ``p`` for the setup inside the block; a refusal or an OS error there releases the
    claim again (an OS error is reported as one line: ``output P: <oserror_what> (reason)``)."""
    lock = claim(p)
    try:
        yield lock
    except CellwetError:
        _release_lock(lock)
        raise
    except OSError as exc:
        _release_lock(lock)
        raise CellwetError(f"output {p}: {oserror_what} ({exc.strerror})") from None
    except BaseException:  # an interrupt during the setup frees the folder for a library caller too
        _release_lock(lock)
        raise


def _has_entries(p: Path, ignore: tuple[str, ...] = ()) -> bool:
    return p.is_dir() and any(e.name != MARKER and e.name not in ignore for e in p.iterdir())


class OutDir:
    """``with OutDir(path, force=...) as out:`` claims ``path``, yields a temporary sibling folder
    to write into, and on success moves it into place (replacing a previous cellwet folder with
    ``force``, as a whole). On an exception the temporary folder is removed (``keep_on`` lists
    exception types after which it is committed anyway, e.g. a stopped simulation's diagnosis;
    ``keep_if(tmp)`` decides for an interrupt, e.g. keep a checkpoint to resume from).

    Such a partial result never replaces previous results: when ``path`` already holds outputs
    (``force``), it goes beside them, to :attr:`partial_path` (``NAME.stopped``, or
    ``NAME.stopped-2``, ... when that one holds files cellwet did not write or is in use),
    claimed from the start. :attr:`committed_to` says where the outputs went (None: nowhere).

    The staging folder records its owner (:data:`OWNER_FILE`: pid, host); staging folders that
    dead processes left beside ``path`` are removed with a log line (:func:`tidy_staging`).
    ``resume`` continues what ``path`` or such a folder holds: the newest of the files named in
    ``adopt`` (a checkpoint) found there is carried into the new staging folder
    (:attr:`adopted` maps each name to where it was found), the dead folders go when the outputs
    are committed, and a folder holding only cellwet's files is replaced as a whole then.
    ``adopt_check(name, path)`` (optional) says whether a found file may be continued: None when
    it may, else a one-line reason; the newest that may is adopted, and when none may the newest's
    reason is raised (:class:`~cellwet.CellwetError`)."""

    def __init__(self, path: str | os.PathLike, *, force: bool = False, command: str = "",
                 keep_on: tuple[type[BaseException], ...] = (), keep_if=None, resume: bool = False,
                 adopt: tuple[str, ...] = (), adopt_check=None):
        _require_path(path)
        self.path = Path(path)
        self.force = force
        self.command = command
        self.keep_on = keep_on
        self.keep_if = keep_if
        self.resume = resume
        self.adopt = tuple(adopt) if resume else ()
        self.adopt_check = adopt_check
        self.adopted: dict[str, Path] = {}
        self.tmp: Path | None = None
        self.partial_path: Path = self.path
        self.committed_to: Path | None = None
        self._locks: list[Path] = []
        self._superseded: list[Path] = []

    def __enter__(self) -> Path:
        p = self.path
        with _claimed_for_setup(p, "cannot create a folder beside it") as lock:
            stale = tidy_staging(p, lock=lock, keep=self.adopt)
            _check_target(p, force=self.force, resume=self.resume, adopt=self.adopt)
            try:
                self.tmp = Path(tempfile.mkdtemp(dir=p.absolute().parent, prefix=f".{p.name}.cellwet-tmp-"))
                _ACTIVE_STAGING.add(self.tmp.absolute())
                os.chmod(self.tmp, dir_mode())
                _write_owner(self.tmp, command=self.command)
                self._adopt(p, stale)
                if (self.keep_on or self.keep_if is not None) and _has_entries(p, ignore=self.adopt):
                    self.partial_path, aside = _claim_aside(p)
                    self._locks.append(aside)
            except BaseException:
                self._discard_tmp()
                self._release()
                raise
            self._locks.append(lock)
        return self.tmp

    def _adopt(self, p: Path, stale: list[Path]) -> None:
        """Carry the newest of each ``adopt`` file (in ``p`` or a dead staging folder) that
        ``adopt_check`` accepts into the new staging folder, as a hard link (a copy where links
        fail): the original stays where it is until the outputs are committed, so a refusal or a
        crash loses nothing. When none is accepted, the newest one's reason is raised."""
        for name in self.adopt:
            found = [d / name for d in stale if (d / name).is_file()]
            if (p / name).is_file():
                found.append(p / name)
            if not found:
                continue
            found.sort(key=lambda f: f.stat().st_mtime, reverse=True)
            src, refusals = None, []
            for f in found:
                why = None if self.adopt_check is None else self.adopt_check(name, f)
                if why is None:
                    src = f
                    break
                refusals.append(why)
            if src is None:
                raise CellwetError(refusals[0])
            for why in refusals:
                log.warning("not continued (a newer one than %s): %s", src, why)
            try:
                os.link(src, self.tmp / name)
            except OSError:
                shutil.copy2(src, self.tmp / name)
            self.adopted[name] = src
        self._superseded = stale

    def __exit__(self, etype, exc, tb) -> bool:
        try:
            interrupted = etype is not None and issubclass(etype, (KeyboardInterrupt, SystemExit))
            if etype is None:
                self.commit()
            elif ((self.keep_on and issubclass(etype, self.keep_on))
                  or (interrupted and self.keep_if is not None and self.keep_if(self.tmp))):
                self.commit(self.partial_path)
            else:
                self._discard_tmp()
        finally:
            self._release()
        return False

    def _discard_tmp(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            _ACTIVE_STAGING.discard(self.tmp.absolute())

    def _release(self) -> None:
        while self._locks:
            _release_lock(self._locks.pop())

    def commit(self, target: Path | None = None) -> None:
        """Move the staged folder to ``target`` (default: the output folder), replacing what a
        previous cellwet run left there as a whole."""
        p, tmp = (target or self.path), self.tmp
        # the aside folder was checked to hold only cellwet's; a resumed run replaces the folder
        # it resumed (checked for files cellwet did not write when it started)
        force = self.force or self.resume or p != self.path
        (tmp / OWNER_FILE).unlink(missing_ok=True)
        files = sorted(str(f.relative_to(tmp)) for f in tmp.rglob("*") if f.is_file())
        write_json(tmp / MARKER, {"command": self.command, "files": files, **provenance()})
        old = None
        if p.is_dir():
            _check_target(p, force=force, resume=False)  # again: it may have changed meanwhile
            if any(p.iterdir()):
                old = Path(tempfile.mkdtemp(dir=p.absolute().parent, prefix=f".{p.name}.cellwet-old-"))
                _write_owner(old, command=self.command)  # a crash before the rename back is undone
                os.rename(p, old / p.name)
            else:
                p.rmdir()
        try:
            os.rename(tmp, p)
        except OSError as exc:
            if old is not None:
                os.rename(old / p.name, p)  # put the previous results back
                shutil.rmtree(old, ignore_errors=True)
            self._discard_tmp()
            raise CellwetError(f"output {p}: cannot move the results into place ({exc.strerror})") from None
        _ACTIVE_STAGING.discard(tmp.absolute())
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        for d in self._superseded:  # the dead runs' staging folders this one continued
            shutil.rmtree(d, ignore_errors=True)
        self._superseded = []
        self.committed_to = p


def _claim_aside(p: Path) -> tuple[Path, Path]:
    """A folder beside ``p`` for a partial result, and its claim's lock: the first of
    ``NAME.stopped``, ``NAME.stopped-2``, ... that holds nothing cellwet did not write and can
    be claimed."""
    for i in range(1, 100):
        c = p.with_name(f"{p.name}.stopped" + (f"-{i}" if i > 1 else ""))
        if c.exists() and (not c.is_dir() or c.is_symlink() or _foreign_entries(c)):
            continue
        try:
            return c, claim(c)
        except CellwetError:
            continue
    raise CellwetError(f"output {p}: no free folder beside it for a partial result ({p.name}.stopped-N)")


# ------------------------------------------------------------------------------------ misc
def markdown_cell(text: str) -> str:
    """Text as one markdown table cell: a ``|`` escaped (``\\|``), so that a label or a formula
    such as ``int |phi u_x| dx`` stays one cell, and line breaks made spaces."""
    return " ".join(str(text).split()).replace("|", "\\|")


def markdown_table(df, columns: dict[str, str]) -> str:
    """A markdown table of ``df``: ``columns`` maps a header to a format string over a row's
    fields, e.g. ``{"speed (um/s)": "{speed_um_per_s:.4g}"}``; every cell through
    :func:`markdown_cell`."""
    lines = ["| " + " | ".join(markdown_cell(c) for c in columns) + " |", "|" + "---|" * len(columns)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(markdown_cell(f.format(**r.to_dict())) for f in columns.values()) + " |")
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
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.ndarray):
        return strict_json_value(o.tolist())
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
