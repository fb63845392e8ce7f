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


class Counter:
    """Progress of ``total`` items that finish one by one, out of order (a sweep's runs).

    On a terminal (and not in quiet mode) a tqdm bar on ``stream``; elsewhere (a log file, a pipe)
    no bar: one plain line at most every ``log_every_s`` seconds and at the last item, so a long
    sweep's log shows where it is without a bar per run. ``update(note)`` counts one item; ``note``
    (e.g. the run's wall time or error) goes into the bar's postfix or the line.
    """

    def __init__(self, total: int, *, done: int = 0, desc: str = "", stream=None, log_every_s: float = 30.0):
        import time

        self.total, self.done, self.desc = int(total), int(done), desc
        self.stream = stream if stream is not None else sys.stderr
        self.log_every_s = float(log_every_s)
        self._clock = time.monotonic
        self._last = self._clock()
        self._bar = None
        if _STATE["bars"] and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, desc=desc or None, file=self.stream,
                             leave=False, dynamic_ncols=True)

    def update(self, note: str = "") -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(1)
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            if self.done >= self.total:
                self._bar.close()
            return
        now = self._clock()
        if self.done >= self.total or now - self._last >= self.log_every_s or note.startswith("error"):
            self._last = now
            print(f"{self.desc}: {self.done}/{self.total}" + (f" ({note})" if note else ""), file=self.stream,
                  flush=True)
