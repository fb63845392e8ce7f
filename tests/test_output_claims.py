"""Output-folder claims (cellwet.outputs): an flock held for the claim's life, so a dead process's
claim is free and two live processes never both hold one; one lock for every spelling of a
folder; a partial result never replaces previous ones; prepared folders are released."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cellwet import CellwetError
from cellwet.outputs import MARKER, OutDir, claim, prepare_out_dir, release, releases_out_dirs

ROOT = Path(__file__).resolve().parents[1]

HOLD = """
import sys, time
from cellwet.outputs import claim
from cellwet import CellwetError
try:
    claim(sys.argv[1])
except CellwetError as exc:
    print("refused:", exc, flush=True)
    sys.exit(3)
print("held", flush=True)
time.sleep(float(sys.argv[2]))
"""


def _python(code: str, *args, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", code, *map(str, args)], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _holder(path, seconds=30.0) -> subprocess.Popen:
    """A live process holding a claim of ``path`` (started once it said so)."""
    p = _python(HOLD, path, seconds)
    assert p.stdout.readline().strip() == "held", p.communicate()
    return p


def test_a_live_holder_refuses_a_second_claim_naming_it_and_its_end_frees_the_folder(tmp_path):
    out = tmp_path / "o"
    h = _holder(out)
    try:
        with pytest.raises(CellwetError, match=f"in use by another cellwet run \\(process {h.pid} "):
            claim(out)
    finally:
        h.send_signal(signal.SIGKILL)  # dies without releasing: the kernel frees the flock
        h.communicate(timeout=30)
    assert (tmp_path / ".o.cellwet.lock").exists()  # left behind, but nobody holds it
    claim(out)
    info = json.loads((tmp_path / ".o.cellwet.lock").read_text())
    assert info["pid"] == os.getpid()
    release(out)
    assert not (tmp_path / ".o.cellwet.lock").exists()


def test_a_lock_file_naming_a_live_process_is_free_when_nobody_holds_it(tmp_path):
    # the lock file's content is information, not the lock: a reused pid does not block
    (tmp_path / ".o.cellwet.lock").write_text(json.dumps({"pid": os.getppid(), "host": os.uname().nodename,
                                                          "since": 0}))
    claim(tmp_path / "o")
    release(tmp_path / "o")


RACE = """
import os, sys, time
from cellwet.outputs import claim
from cellwet import CellwetError
start = float(sys.argv[2])
while time.time() < start:
    pass
try:
    claim(sys.argv[1])
except CellwetError:
    print("refused", flush=True)
    sys.exit(0)
print("won", flush=True)
t0 = time.time()
while not os.path.exists(sys.argv[3]) and time.time() - t0 < 60:  # hold until every racer spoke
    time.sleep(0.01)
"""


def test_of_processes_racing_for_a_stale_lock_exactly_one_wins(tmp_path):
    (tmp_path / ".o.cellwet.lock").write_text(json.dumps({"pid": 2 ** 22 + 7, "host": os.uname().nodename,
                                                          "since": 0}))
    stop = tmp_path / "stop"
    start = time.time() + 1.0
    procs = [_python(RACE, tmp_path / "o", start, stop) for _ in range(5)]
    outs = [p.stdout.readline().strip() for p in procs]
    stop.touch()
    for p in procs:
        p.communicate(timeout=60)
    assert sorted(outs) == ["refused"] * 4 + ["won"], outs


def test_every_spelling_of_a_folder_shares_one_lock(tmp_path):
    real = tmp_path / "real"
    (real / "runs").mkdir(parents=True)
    (tmp_path / "link").symlink_to(real, target_is_directory=True)  # a symlinked parent
    (tmp_path / "alias").symlink_to(real / "runs", target_is_directory=True)  # the folder itself
    h = _holder(real / "runs" / "o")
    try:
        for spelling in (tmp_path / "link" / "runs" / "o", tmp_path / "link" / "runs" / ".." / "runs" / "o"):
            with pytest.raises(CellwetError, match="in use"):
                claim(spelling)
        (real / "runs" / "o").mkdir()
        (tmp_path / "o_alias").symlink_to(real / "runs" / "o", target_is_directory=True)
        with pytest.raises(CellwetError, match="in use"):
            claim(tmp_path / "o_alias")
        with pytest.raises(CellwetError, match="in use"):
            claim(tmp_path / "alias" / "o")
    finally:
        h.kill()
        h.communicate(timeout=30)
    assert [p.name for p in (real / "runs").iterdir() if p.name.endswith(".lock")] == [".o.cellwet.lock"]


def _previous_results(out: Path) -> dict:
    with OutDir(out, command="test") as tmp:
        (tmp / "summary.json").write_text('{"old": true}\n')
    return {p.name: p.read_bytes() for p in out.iterdir()}


class Stopped(CellwetError):
    pass


def test_a_partial_result_goes_beside_previous_results_never_over_them(tmp_path):
    out = tmp_path / "run"
    before = _previous_results(out)
    od = OutDir(out, force=True, keep_on=(Stopped,))
    with pytest.raises(Stopped):
        with od as tmp:
            assert od.partial_path == tmp_path / "run.stopped"
            (tmp / "diagnosis.csv").write_text("new\n")
            raise Stopped("unstable")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert od.committed_to == tmp_path / "run.stopped"
    assert (tmp_path / "run.stopped" / "diagnosis.csv").read_text() == "new\n"
    # an interrupt whose staging is worth keeping (a checkpoint) likewise; the old partial result
    # (cellwet's own) is replaced as a whole; a folder with a user's file in it is passed over
    od = OutDir(out, force=True, keep_if=lambda tmp: True)
    with pytest.raises(KeyboardInterrupt):
        with od as tmp:
            (tmp / "checkpoint.npz").write_bytes(b"x")
            raise KeyboardInterrupt
    assert sorted(p.name for p in (tmp_path / "run.stopped").iterdir()) == [MARKER, "checkpoint.npz"]
    (tmp_path / "run.stopped" / "my_notes.txt").write_text("mine\n")
    od = OutDir(out, force=True, keep_on=(Stopped,))
    with pytest.raises(Stopped):
        with od as tmp:
            raise Stopped("again")
    assert od.committed_to == tmp_path / "run.stopped-2"
    assert (tmp_path / "run.stopped" / "my_notes.txt").read_text() == "mine\n"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # without previous results the partial result is the output folder itself; a success replaces
    od = OutDir(tmp_path / "fresh", keep_on=(Stopped,))
    with pytest.raises(Stopped):
        with od:
            raise Stopped("x")
    assert od.committed_to == tmp_path / "fresh" and (tmp_path / "fresh" / MARKER).exists()
    with OutDir(out, force=True, keep_on=(Stopped,)) as tmp:
        (tmp / "summary.json").write_text('{"new": true}\n')
    assert (out / "summary.json").read_text() == '{"new": true}\n'
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".lock")]


def test_simulate_force_that_stops_keeps_the_previous_results(tmp_path):
    from cellwet.sim.run import SimulationError
    from cellwet.sim.scene import build_scene
    from cellwet.workflows.simulate import simulate_scene

    out = tmp_path / "run"
    ok = build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 1.0})
    summary = simulate_scene(ok, out, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 2.0, "dt_s": 0.5})
    with pytest.raises(SimulationError) as exc:
        simulate_scene(bad, out, force=True, progress=False)
    msg = str(exc.value)
    assert f"in {tmp_path / 'run.stopped'})" in msg and f"the previous results in {out} are kept" in msg
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert json.loads((out / "summary.json").read_text())["sim_time_s"] == summary["sim_time_s"]
    assert (tmp_path / "run.stopped" / "fields_at_stop.npz").exists()
    assert not (tmp_path / "run.stopped" / "summary.json").exists()


def test_prepared_folders_are_released_by_with_and_by_the_decorated_caller(tmp_path):
    lock = tmp_path / ".a.cellwet.lock"
    with prepare_out_dir(tmp_path / "a") as outp:
        assert outp == tmp_path / "a" and outp.is_dir() and lock.exists()
    assert not lock.exists()

    @releases_out_dirs
    def command(out, fail=False):
        outp = prepare_out_dir(out, force=True)
        (outp / "x.csv").write_text("1\n")
        assert lock.exists()
        if fail:
            raise CellwetError("failed")
        return outp

    command(tmp_path / "a")
    assert not lock.exists()
    with pytest.raises(CellwetError):
        command(tmp_path / "a", fail=True)
    assert not lock.exists()
    h = _holder(tmp_path / "a", 0.1)  # free for another process
    h.communicate(timeout=30)


def test_a_claim_is_released_once_and_by_what_was_claimed(tmp_path):
    lock = tmp_path / ".a.cellwet.lock"

    @releases_out_dirs
    def command(out):
        outer = claim(out)  # the caller's own claim of the folder, held past the prepared one
        with prepare_out_dir(out, force=True) as outp:
            (outp / "x.csv").write_text("1\n")
        outp.release_claim()  # again: nothing more to release
        assert lock.exists()  # the caller's claim still holds
        release(out)
        return outer

    assert command(tmp_path / "a") == lock and not lock.exists()
    # an output folder that is a symbolic link is refused (committing would replace the link)
    target = tmp_path / "target"
    target.mkdir()
    (tmp_path / "link").symlink_to(target, target_is_directory=True)
    for make in (lambda: OutDir(tmp_path / "link").__enter__(), lambda: prepare_out_dir(tmp_path / "link")):
        with pytest.raises(CellwetError, match=f"a symbolic link; give the folder it points to \\({target}\\)"):
            make()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".lock")]
