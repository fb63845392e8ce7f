"""cellwet.parallel.process_pool: a stopped caller stops its pool (queued work is not run)."""

import os
import signal
import time

import pytest

from cellwet.parallel import process_pool


def _task(i, folder, long_s):
    time.sleep(long_s if i < 2 else 0.05)
    open(os.path.join(folder, f"done{i}"), "w").close()
    return i


@pytest.mark.parametrize("stop", [SystemExit(143), KeyboardInterrupt(), RuntimeError("a run failed")])
def test_leaving_by_an_exception_runs_no_queued_task_and_does_not_wait_for_running_ones(tmp_path, stop):
    t0 = time.perf_counter()
    with pytest.raises(type(stop)):
        with process_pool(2) as ex:
            [ex.submit(_task, i, str(tmp_path), 30.0) for i in range(12)]
            time.sleep(0.5)  # the two long tasks are running, ten are queued
            raise stop
    # a plain ProcessPoolExecutor would wait 30 s for the running two, then run the other ten
    assert time.perf_counter() - t0 < 20.0
    assert sorted(os.listdir(tmp_path)) == []


def test_leaving_normally_waits_for_every_task(tmp_path):
    with process_pool(2) as ex:
        futs = [ex.submit(_task, i, str(tmp_path), 0.05) for i in range(6)]
    assert [f.result() for f in futs] == list(range(6))
    assert len(os.listdir(tmp_path)) == 6


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def test_workers_that_inherited_cellwets_sigterm_handler_are_stopped_too(tmp_path):
    # cellwet turns SIGTERM into SystemExit (cli._terminate_cleanly); a forked worker inherits it,
    # catches the SystemExit its task raises and waits for more work: it must be killed, not joined
    old = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        t0 = time.perf_counter()
        with pytest.raises(SystemExit):
            with process_pool(2) as ex:
                [ex.submit(_task, i, str(tmp_path), 30.0) for i in range(6)]
                time.sleep(0.5)
                raise SystemExit(143)
        assert time.perf_counter() - t0 < 20.0
        assert os.listdir(tmp_path) == []
    finally:
        signal.signal(signal.SIGTERM, old)


def _square(x):
    time.sleep(0.05 * (5 - x))  # the first items finish last
    return x * x


def test_ordered_map_yields_in_the_order_of_the_items_whatever_finishes_first():
    from cellwet.parallel import as_completed, ordered_map, result

    with process_pool(2) as ex:
        assert list(ordered_map(ex, _square, range(5))) == [0, 1, 4, 9, 16]
        futs = [ex.submit(_square, x) for x in range(4)]
        assert sorted(result(f) for f in as_completed(futs)) == [0, 1, 4, 9]
