"""The progress counter: a bar on a terminal only; in a log, plain lines at most every log_every_s
seconds and at the end, never bar characters."""

import io

from cellwet.progress import Counter


def test_counter_writes_no_bar_into_a_log_only_timed_lines_and_the_last():
    log = io.StringIO()
    c = Counter(5, done=1, desc="sweep: runs done", stream=log, log_every_s=1e9)
    for _ in range(4):
        c.update("last 3 s")
    lines = log.getvalue().splitlines()
    assert lines == ["sweep: runs done: 5/5 (last 3 s)"]
    assert "#" not in log.getvalue()


def test_counter_names_every_stopped_run_in_a_log():
    log = io.StringIO()
    c = Counter(3, stream=log, desc="sweep: runs done", log_every_s=1e9)
    c.update("last 1 s")
    c.update("error: the cell split into 2 pieces")
    assert log.getvalue().splitlines() == ["sweep: runs done: 2/3 (error: the cell split into 2 pieces)"]
