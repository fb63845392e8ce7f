"""Progress bars and log verbosity, one tiny API for every command.

* :func:`progress` wraps an iterable in a tqdm bar on stderr. The bar is shown only on a terminal
  (off when stderr is a file or a pipe: logs stay clean) and never after ``configure_logging(-1)``
  (``cellwet -q``).
* :func:`configure_logging` sets the ``cellwet`` logger's level from the command line's ``-v`` /
  ``-q`` count: -1 (quiet) errors only, 0 warnings, 1 info, 2 or more debug. Library code logs with
  ``logging.getLogger(__name__)``; only the command line calls this.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable

_STATE = {"bars": True}


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is when a message is emitted (not the stream
    of the moment it was made: a redirected or captured stderr gets the messages)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def configure_logging(verbosity: int = 0) -> None:
    """Set the ``cellwet`` logger's level (and whether progress bars show) from a verbosity:
    ``-1`` quiet (errors, no bars), ``0`` warnings, ``1`` info, ``>= 2`` debug. Messages go to
    stderr as ``cellwet: message``."""
    level = (logging.ERROR if verbosity < 0 else logging.WARNING if verbosity == 0
             else logging.INFO if verbosity == 1 else logging.DEBUG)
    log = logging.getLogger("cellwet")
    log.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        h = _StderrHandler()
        h.setFormatter(logging.Formatter("cellwet: %(message)s"))
        log.addHandler(h)
        log.propagate = False
    _STATE["bars"] = verbosity >= 0


def progress(iterable: Iterable, *, total: int | None = None, desc: str | None = None):
    """``iterable`` with a progress bar on stderr (tqdm), shown only on a terminal and not in
    quiet mode; otherwise ``iterable`` itself, unchanged."""
    if not _STATE["bars"] or not getattr(sys.stderr, "isatty", lambda: False)():
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True)
