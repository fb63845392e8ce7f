"""Progress bars and ``-v`` / ``-q`` (:mod:`cellwet.progress`): a bar only on a terminal and not
with -q, the logger's level from the flags, and the one-line 'where it runs' message of analyze."""

import io
import logging

import numpy as np
import pytest
import tifffile

from cellwet import progress as prog
from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main


@pytest.fixture(autouse=True)
def _reset_logging():
    yield
    prog.configure_logging(0)


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_a_bar_only_on_a_terminal_and_not_when_quiet(monkeypatch):
    items = [1, 2, 3]
    prog.configure_logging(0)
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert prog.progress(items, total=3, desc="x") is items  # a file or pipe: no bar
    tty = FakeTTY()
    monkeypatch.setattr("sys.stderr", tty)
    bar = prog.progress(items, total=3, desc="frames")
    assert bar is not items and list(bar) == items
    assert "frames:" in tty.getvalue() and "0/3" in tty.getvalue()  # drawn on the terminal
    prog.configure_logging(-1)
    assert prog.progress(items, total=3) is items


@pytest.mark.parametrize("verbosity, level", [(-1, logging.ERROR), (0, logging.WARNING), (1, logging.INFO),
                                              (2, logging.DEBUG), (5, logging.DEBUG)])
def test_verbosity_sets_the_cellwet_logger(verbosity, level):
    prog.configure_logging(verbosity)
    log = logging.getLogger("cellwet")
    assert log.level == level
    assert sum(isinstance(h, prog._StderrHandler) for h in log.handlers) == 1  # never added twice


def tiny_experiment(tmp_path):
    lab = np.zeros((8, 60, 200), np.uint16)
    for t in range(8):
        lab[t, 20:30, 80 + t:90 + t] = 1
    write_ome_tiff(tmp_path / "s.ome.tif", np.random.default_rng(0).integers(90, 110, lab.shape).astype(np.uint16),
                   axes="TYX", pixel_size_um=1.0, frame_interval_s=15.0)
    tifffile.imwrite(tmp_path / "m.tif", lab)
    man = tmp_path / "manifest.csv"
    man.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                   "frame_interval_s,masks\ns.ome.tif,dic,1,5,PDMS,200,,,m.tif\n")
    return man


@pytest.mark.parametrize("flags, where", [(["-v", "analyze"], "top"), (["analyze", "-v"], "sub")])
def test_verbose_says_where_the_stacks_run(tmp_path, capsys, flags, where):
    man = tiny_experiment(tmp_path)
    assert main(flags + [str(man), "--out", str(tmp_path / "an")]) == 0
    err = capsys.readouterr().err
    assert "cellwet: analyze: 1 stack(s) and 0 confocal pair(s) on 1 process(es)" in err


def test_quiet_and_default_print_nothing_on_stderr(tmp_path, capsys):
    man = tiny_experiment(tmp_path)
    assert main(["analyze", str(man), "--out", str(tmp_path / "a"), "-q"]) == 0
    assert main(["analyze", str(man), "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""
