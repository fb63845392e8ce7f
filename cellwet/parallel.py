"""A process pool that stops when its caller does.

``with ProcessPoolExecutor(...) as ex:`` waits, on leaving the block, for every future submitted,
started or not: a sweep that submitted its 75 runs and was stopped (an error, Ctrl-C, the SIGTERM
that ``cellwet`` turns into an exit) went on running all of them, storing none (measured: `cellwet
reproduce all --jobs 2` ran on for minutes after SIGTERM with its progress frozen). :func:`process_pool`
cancels the futures not started and stops the workers still running instead; what the caller has
already stored (a sweep's cache) stays, so the same command resumes. A wait without a timeout
handles a signal only when a future completes (7 s after SIGTERM in a `reproduce fig3`, measured);
:func:`as_completed`, :func:`wait_first`, :func:`result` and :func:`ordered_map` wake every
:data:`POLL_S`.

A known rare risk: a worker killed while it was sending a large result (a sweep's kept final state,
about 200 kB) leaves a partial message in the result pipe, and the executor's manager thread can then
wait on it at the interpreter's exit.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures import TimeoutError as FutureTimeout
from contextlib import contextmanager

# how often a wait for futures wakes, so that a signal (SIGTERM made an exit) is handled within it
POLL_S = 0.5
# how long a killed worker is waited for
JOIN_S = 5.0


@contextmanager
def process_pool(max_workers: int):
    """A :class:`~concurrent.futures.ProcessPoolExecutor` of ``max_workers`` processes; leaving the
    block by an exception (``BaseException``: also ``KeyboardInterrupt`` and ``SystemExit``)
    cancels the queued futures, kills the running workers and re-raises, and leaving it
    normally waits for every future as the executor does."""
    ex = ProcessPoolExecutor(max_workers=max_workers)
    try:
        yield ex
    except BaseException:
        workers = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        # the running workers are killed, not terminated: their results would not be stored (the
        # caller is unwinding), and a worker that inherited cellwet's SIGTERM handler would catch
        # the SystemExit in its task and go on to the calls already queued to it
        for p in workers:
            if p.is_alive():
                p.kill()
        for p in workers:
            p.join(timeout=JOIN_S)
        raise
    ex.shutdown(wait=True)


def wait_first(futures) -> tuple[set, set]:
    """(done, not done) once at least one of ``futures`` is done, waking every :data:`POLL_S`."""
    pending = set(futures)
    while True:
        done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
        if done or not pending:
            return done, pending


def as_completed(futures):
    """``futures`` as they complete (:func:`concurrent.futures.as_completed`), waking every
    :data:`POLL_S`."""
    pending = set(futures)
    while pending:
        done, pending = wait_first(pending)
        yield from done


def result(future):
    """``future.result()``, waking every :data:`POLL_S`."""
    while True:
        try:
            return future.result(timeout=POLL_S)
        except FutureTimeout:
            continue


def ordered_map(ex, fn, items):
    """``ex.map(fn, items)``: every item submitted at once, the results yielded in order, each
    waited for by :func:`result`."""
    futures = [ex.submit(fn, item) for item in items]
    for f in futures:
        yield result(f)
