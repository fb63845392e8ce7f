"""Resume and staging (issue 29): a run killed with SIGKILL resumes from the checkpoint in its
staging folder (its owner process dead) to the uninterrupted run's result; a live run's folder is
refused to a second process naming it and its pid; ``--resume`` never reruns a finished folder;
staging folders of dead processes are cleaned with a line (simulate and analyze); and a
``--scheduler`` port where something other than Dask answers is said to be so."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.cli import main
from cellwet.outputs import MARKER, OWNER_FILE, OutDir, claim, owner_record, release_lock, tidy_staging

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_analyze_scheduler import experiment  # noqa: E402

DRAFT = ["single_substrate", "--preset", "draft", "--quiet"]


def cli(*args):
    """Start ``cellwet ARGS`` as a separate process (this checkout first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "cellwet.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(pred, proc, what, timeout=60.0):
    t0 = time.time()
    while not pred() and proc.poll() is None and time.time() - t0 < timeout:
        time.sleep(0.01)
    assert pred(), f"never saw {what} (the run ended: rc {proc.poll()})"


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def fake_staging(parent: Path, name: str, owner: dict | None, files=("partial.csv",)) -> Path:
    d = parent / f".{name}.cellwet-tmp-{len(list(parent.iterdir()))}abc"
    d.mkdir()
    if owner is not None:
        (d / OWNER_FILE).write_text(json.dumps(owner))
    for f in files:
        (d / f).write_bytes(b"x")
    return d


# ------------------------------------------------------------------------------------ resume
def test_a_sigkilled_run_resumes_from_its_staged_checkpoint_to_the_uninterrupted_result(tmp_path):
    from cellwet.sim.scene import build_scene
    from cellwet.workflows.simulate import simulate_scene

    out = tmp_path / "run"
    sets = ["--set", "max_time_s=120", "--set", "adhesion_pN=20"]
    a = cli("simulate", *DRAFT, *sets, "--checkpoint-every-s", "5", "--out", out)
    staged = lambda: list(tmp_path.glob(".run.cellwet-tmp-*/checkpoint.npz"))  # noqa: E731
    try:
        wait_for(staged, a, "the first checkpoint in the staging folder")
        # while it runs, a second process is refused, naming the folder and the run's pid
        assert main(["simulate", *DRAFT, *sets, "--resume", "--out", str(out)]) == 2
        os.kill(a.pid, signal.SIGKILL)
    finally:
        a.kill()
        a.communicate(timeout=60)
    assert a.returncode == -signal.SIGKILL
    (stage,) = [p.parent for p in staged()]
    owner = json.loads((stage / OWNER_FILE).read_text())
    assert owner["pid"] == a.pid and owner["host"] == socket.gethostname()
    assert not out.exists()

    b = cli("simulate", *DRAFT, *sets, "--checkpoint-every-s", "5", "--resume", "--out", out)
    _, err = b.communicate(timeout=300)
    assert b.returncode == 0, err
    m = re.search(rf"resuming from {re.escape(str(stage / 'checkpoint.npz'))} at t = ([0-9.]+) s", err)
    assert m, err
    s = json.loads((out / "summary.json").read_text())
    assert float(m.group(1)) > 0 and s["resumed_from_t_s"] == pytest.approx(float(m.group(1)), abs=0.01)
    # the killed run's staging folder is gone, the outputs committed with their marker, no claim left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [MARKER, "fields.npz", "shape.png", "summary.json", "timeseries.csv"])

    # the uninterrupted run, to the resume's accuracy (tests/sim/test_physics.py: the same steps,
    # phi within 1e-12)
    scene = build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 120.0, "adhesion_pN": 20.0})
    ref = simulate_scene(scene, tmp_path / "ref", progress=False)
    assert ref["resumed_from_t_s"] is None
    assert s["steps"] == ref["steps"] and s["stop_reason"] == ref["stop_reason"]
    for k in ("speed_um_per_s", "effective_height_um", "cell_length_um", "sim_time_s", "max_area_drift"):
        assert s[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), k
    with np.load(out / "fields.npz") as f, np.load(tmp_path / "ref" / "fields.npz") as g:
        np.testing.assert_allclose(f["phi"], g["phi"], atol=1e-12)
    pd.testing.assert_frame_equal(pd.read_csv(out / "timeseries.csv"), pd.read_csv(tmp_path / "ref" / "timeseries.csv"),
                                  rtol=1e-9, atol=1e-12)


def test_the_refusal_of_a_live_folder_names_the_folder_and_the_pid(tmp_path, capsys):
    out = tmp_path / "run"
    a = cli("simulate", *DRAFT, "--set", "max_time_s=2000", "--out", out)
    try:
        wait_for(lambda: (tmp_path / ".run.cellwet.lock").exists(), a, "the run's claim")
        time.sleep(0.2)  # the claim's record is written right after the lock
        for argv in (["simulate", *DRAFT, "--resume", "--out", str(out)],
                     ["simulate", *DRAFT, "--force", "--out", str(out)]):
            assert main(argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and f"output folder {out}: in use" in err[0] and f"process {a.pid}" in err[0]
    finally:
        a.kill()
        a.communicate(timeout=60)


def test_resume_of_a_finished_run_reruns_nothing_and_other_settings_are_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *DRAFT, "--set", "max_time_s=3", "--out", str(out)]) == 0
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    capsys.readouterr()
    assert main(["simulate", *DRAFT, "--set", "max_time_s=3", "--resume", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert f"{out} holds this run, finished (t = 3.0 s); nothing to resume, nothing rerun" in cap.err
    assert "finished earlier" in cap.out and "wrote" not in cap.out
    assert main(["simulate", *DRAFT, "--set", "max_time_s=5", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"output folder {out}: holds a finished run of other settings" in err[0]
    assert "max_time_s 3.0 there, 5.0 here" in err[0] and "--force" in err[0]
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_resume_without_a_checkpoint_says_so_and_a_foreign_one_is_refused(tmp_path, capsys):
    out = tmp_path / "new"
    assert main(["simulate", *DRAFT, "--set", "max_time_s=2", "--resume", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"--resume: no checkpoint in {out} nor in a staging folder of a killed run beside it; " \
           "starting at t = 0" in err
    assert json.loads((out / "summary.json").read_text())["resumed_from_t_s"] is None
    # a checkpoint of other settings (here: another adhesion) is not continued as this run
    from cellwet.sim.model import CellModel
    from cellwet.sim.run import default_observers, run
    from cellwet.sim.scene import build_scene

    sc = build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 1.0, "adhesion_pN": 30.0})
    other = tmp_path / "other"
    other.mkdir()
    model = CellModel(sc.params, sc.numerics)
    run(model, observers=default_observers(model, checkpoint=other / "checkpoint.npz", checkpoint_every_s=0.5))
    assert main(["simulate", *DRAFT, "--set", "max_time_s=2", "--resume", "--out", str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"checkpoint {other / 'checkpoint.npz'}: written by a run of other settings" in err[0]
    assert "adhesion_pN 30.0 there, 20.0 here" in err[0]
    assert sorted(p.name for p in other.iterdir()) == ["checkpoint.npz"]  # kept as it was


def _checkpoint(path: Path, *, settings: bool = True, **sets) -> Path:
    """A checkpoint of a 1 s draft ``single_substrate`` run with ``sets``; without ``settings``
    as an earlier release wrote it (the same fields, no ``settings`` in its meta)."""
    from cellwet.sim.model import CellModel
    from cellwet.sim.run import checkpoint_settings, default_observers, load_checkpoint, run, save_checkpoint
    from cellwet.sim.scene import build_scene

    sc = build_scene("single_substrate", preset_name="draft", sets={"max_time_s": 1.0, **sets})
    model = CellModel(sc.params, sc.numerics)
    path.parent.mkdir(parents=True, exist_ok=True)
    run(model, observers=default_observers(model, checkpoint=path, checkpoint_every_s=0.5))
    if not settings:
        save_checkpoint(path, *load_checkpoint(path))
        assert checkpoint_settings(path) is None
    return path


def test_a_checkpoint_without_settings_is_refused_naming_it(tmp_path, capsys):
    # OUT/checkpoint.npz of a 20 pN run written before checkpoints recorded their settings
    out = tmp_path / "o"
    ck = _checkpoint(out / "checkpoint.npz", settings=False, adhesion_pN=20.0)
    before = ck.read_bytes()
    argv = ["simulate", *DRAFT, "--set", "adhesion_pN=15", "--set", "max_time_s=2", "--out", str(out)]
    assert main([*argv, "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"checkpoint {ck}: records no settings" in err[0], err
    assert "--force without --resume starts fresh" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.npz"] and ck.read_bytes() == before
    assert main([*argv, "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["resumed_from_t_s"] is None


def test_a_resume_loads_its_checkpoint_once_for_the_state_the_samples_and_the_settings(tmp_path, monkeypatch):
    import cellwet.sim.run as sim_run

    out = tmp_path / "o"
    t_s = sim_run.load_checkpoint(_checkpoint(out / "checkpoint.npz", adhesion_pN=20.0))[0].t_s
    loads = []
    real_load = np.load
    monkeypatch.setattr(sim_run.np, "load", lambda *a, **k: loads.append(a[0]) or real_load(*a, **k))
    assert main(["simulate", *DRAFT, "--set", "adhesion_pN=20", "--set", "max_time_s=1.5", "--resume",
                 "--out", str(out)]) == 0
    assert [Path(p).name for p in loads] == ["checkpoint.npz"]
    assert t_s > 0.5 and json.loads((out / "summary.json").read_text())["resumed_from_t_s"] == t_s


def test_a_staging_folder_without_an_owner_file_is_never_continued(tmp_path, capsys):
    # an old-style checkpoint of a 20 pN run in a staging folder that records no owner (an earlier
    # release's): never taken for this run's, nor deleted by the resume
    out2 = tmp_path / "p"
    unowned = fake_staging(tmp_path, "p", None, files=())
    ck2 = _checkpoint(unowned / "checkpoint.npz", settings=False, adhesion_pN=20.0)
    argv2 = ["simulate", *DRAFT, "--set", "adhesion_pN=15", "--set", "max_time_s=2", "--out", str(out2)]
    assert main([*argv2, "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"left {unowned} alone: a staging folder that records no owner" in err
    assert f"--resume: no checkpoint in {out2}" in err and "resuming from" not in err
    s = json.loads((out2 / "summary.json").read_text())
    assert s["resumed_from_t_s"] is None and s["params"]["adhesion_pN"] == 15.0
    assert ck2.is_file()


def test_resume_takes_the_newest_checkpoint_of_its_settings_not_a_newer_one_of_others(tmp_path, capsys):
    out = tmp_path / "run"
    mine = _checkpoint(out / "checkpoint.npz", adhesion_pN=20.0)
    stale = fake_staging(tmp_path, "run", {**owner_record(), "pid": dead_pid()}, files=())
    other = _checkpoint(stale / "checkpoint.npz", adhesion_pN=30.0)
    t = mine.stat().st_mtime
    os.utime(other, (t + 60, t + 60))  # the other settings' checkpoint is the newer
    argv = ["simulate", *DRAFT, "--set", "max_time_s=2", "--out", str(out)]
    assert main([*argv, "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"resuming from {mine} at t = " in err, err
    assert f"not continued (a newer one than {mine}): checkpoint {other}: written by a run of other" in err
    assert json.loads((out / "summary.json").read_text())["resumed_from_t_s"] > 0.5
    # none of the run's settings: the newest mismatch is named
    out2 = tmp_path / "run2"
    old = _checkpoint(out2 / "checkpoint.npz", settings=False)
    stale2 = fake_staging(tmp_path, "run2", {**owner_record(), "pid": dead_pid()}, files=())
    other2 = _checkpoint(stale2 / "checkpoint.npz", adhesion_pN=30.0)
    os.utime(other2, (old.stat().st_mtime + 60,) * 2)
    assert main(["simulate", *DRAFT, "--set", "max_time_s=2", "--out", str(out2), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"checkpoint {other2}: written by a run of other settings" in err[0], err
    assert "adhesion_pN 30.0 there, 20.0 here" in err[0]
    assert old.is_file() and other2.is_file()


# ------------------------------------------------------------------------------------ staging
def test_stale_staging_of_dead_processes_is_cleaned_with_a_line_live_ones_are_kept(tmp_path, capsys):
    man = experiment(tmp_path, n=1)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        dead = fake_staging(tmp_path, "a", {**owner_record(), "pid": dead_pid()})
        unowned = fake_staging(tmp_path, "a", None)  # an earlier release's, or killed before its record
        live = fake_staging(tmp_path, "a", {**owner_record(), "pid": sleeper.pid,
                                            "start": Path(f"/proc/{sleeper.pid}/stat").read_text()
                                            .rsplit(")", 1)[1].split()[19]})
        reused = fake_staging(tmp_path, "a", {**owner_record(), "pid": sleeper.pid, "start": "1"})
        remote = fake_staging(tmp_path, "a", {**owner_record(), "host": "elsewhere.example"})
        assert main(["analyze", str(man), "--out", str(tmp_path / "a")]) == 0
        err = capsys.readouterr().err
        for d in (dead, unowned, reused):
            assert not d.exists() and f"removed {d}, the staging folder of a cellwet run that did not finish" in err
        assert live.exists() and remote.exists()
        assert f"left {remote} alone: the staging folder of process" in err and "elsewhere.example" in err
        assert (tmp_path / "a" / "cells.csv").exists() and not (tmp_path / "a" / OWNER_FILE).exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    # simulate too, and a replacement cut short between its two renames is undone
    old = tmp_path / ".b.cellwet-old-xyz"
    (old / "b").mkdir(parents=True)
    (old / OWNER_FILE).write_text(json.dumps({**owner_record(), "pid": dead_pid()}))
    (old / "b" / "summary.json").write_text('{"previous": true}\n')
    dead = fake_staging(tmp_path, "b", {**owner_record(), "pid": dead_pid()}, files=("checkpoint.npz",))
    assert main(["simulate", *DRAFT, "--set", "max_time_s=2", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert f"restored {tmp_path / 'b'} from {old.name}" in err and "not empty" in err.strip().splitlines()[-1]
    assert (tmp_path / "b" / "summary.json").read_text() == '{"previous": true}\n'
    assert not old.exists() and not dead.exists()


def test_a_resume_keeps_the_killed_runs_checkpoint_until_its_outputs_are_committed(tmp_path):
    out = tmp_path / "c"
    stale = fake_staging(tmp_path, "c", {**owner_record(), "pid": dead_pid()}, files=("checkpoint.npz",))
    lock = claim(out)
    try:
        assert tidy_staging(out, lock=lock, keep=("checkpoint.npz",)) == [stale]
    finally:
        release_lock(lock)
    od = OutDir(out, resume=True, adopt=("checkpoint.npz",))
    with pytest.raises(CellwetError, match="refused"):
        with od as tmp:
            assert od.adopted == {"checkpoint.npz": stale / "checkpoint.npz"}
            assert (tmp / "checkpoint.npz").read_bytes() == b"x" and json.loads(
                (tmp / OWNER_FILE).read_text())["pid"] == os.getpid()
            raise CellwetError("refused")
    assert (stale / "checkpoint.npz").read_bytes() == b"x"  # a refusal loses nothing
    with OutDir(out, resume=True, adopt=("checkpoint.npz",)) as tmp:
        (tmp / "summary.json").write_text("{}\n")
    assert not stale.exists() and sorted(p.name for p in out.iterdir()) == [MARKER, "checkpoint.npz", "summary.json"]


# ------------------------------------------------------------------------------------ scheduler
class NotDask:
    """A TCP server on 127.0.0.1 that is not a Dask scheduler: it accepts and closes, sends
    another protocol's banner, or holds the connection saying nothing."""

    def __init__(self, mode: str):
        self.mode, self.held = mode, []
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            if self.mode == "banner":
                c.sendall(b"SSH-2.0-OpenSSH_8.9p1 Ubuntu-3ubuntu0.1\r\n")
            if self.mode == "silent":
                self.held.append(c)
            else:
                c.close()

    def close(self):
        self.sock.close()
        for c in self.held:
            c.close()


@pytest.mark.parametrize("mode", ["close", "banner"])
def test_a_scheduler_port_that_is_not_dask_is_said_to_be_so(tmp_path, capsys, mode):
    pytest.importorskip("distributed")
    man = experiment(tmp_path, n=1)
    srv = NotDask(mode)
    try:
        assert main(["analyze", str(man), "--scheduler", srv.address, "--out", str(tmp_path / "x")]) == 2
    finally:
        srv.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--scheduler '{srv.address}': cannot talk to a Dask scheduler there" in err[0]
    assert "memory" not in err[0] and not (tmp_path / "x").exists()


def test_a_silent_port_and_a_closed_one_are_one_line_each_for_the_sweep_too():
    pytest.importorskip("distributed")
    from cellwet.sim.sweep import _dask_client

    srv = NotDask("silent")
    try:
        t0 = time.time()
        with pytest.raises(CellwetError, match=r"cannot talk to a Dask scheduler there \(.* sent no Dask "
                                               r"handshake within 0.5 s"):
            _dask_client(srv.address, timeout_s=0.5)
        assert time.time() - t0 < 5
    finally:
        srv.close()
    with pytest.raises(CellwetError, match=r"--scheduler 'tcp://127.0.0.1:1': cannot connect to a Dask scheduler"):
        _dask_client("tcp://127.0.0.1:1", timeout_s=0.5)
    with pytest.raises(CellwetError, match=r"--scheduler 'tcp://nohost': expected tcp://HOST:PORT"):
        _dask_client("tcp://nohost")
    # a port of non-ASCII digits (str.isdigit takes '²') is refused in one line, not int()'s ValueError
    with pytest.raises(CellwetError, match=r"expected tcp://HOST:PORT"):
        _dask_client("tcp://host:\u00b2")


@pytest.mark.parametrize("command", ["analyze", "fit"])
def test_analyze_and_fit_refuse_a_bad_scheduler_address_before_any_work(command, tmp_path):
    pytest.importorskip("distributed")
    from cellwet.workflows.analyze import analyze_manifest
    from cellwet.workflows.fit import fit_command

    out = tmp_path / "out"
    with pytest.raises(CellwetError, match=r"--scheduler 'BAD': expected tcp://HOST:PORT"):
        if command == "analyze":
            analyze_manifest(str(tmp_path / "no-manifest.csv"), out=str(out), scheduler="BAD")
        else:
            fit_command(tmp_path / "analysis", config=tmp_path / "fit.toml", out=out, scheduler="BAD")
    assert not out.exists()


# ------------------------------------------------------------------ what a resume may replace
def test_a_resume_into_a_users_folder_with_nothing_to_continue_is_refused_and_keeps_it(tmp_path, capsys):
    # no record of a cellwet run (.cellwet-out.json) and no checkpoint: a resume would start at 0
    # and its commit would replace the folder; a user's timeseries.csv is kept
    out = tmp_path / "mine"
    out.mkdir()
    (out / "timeseries.csv").write_text("my own table\n")
    assert main(["simulate", *DRAFT, "--set", "max_time_s=1", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"output folder {out}: holds timeseries.csv and no record of a cellwet run" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["timeseries.csv"]
    assert (out / "timeseries.csv").read_text() == "my own table\n"


def test_a_folder_named_like_an_output_file_is_a_users_and_force_keeps_it(tmp_path, capsys):
    # checkpoint.npz and timeseries.csv are files cellwet writes; folders of those names are not its
    out = tmp_path / "o"
    (out / "checkpoint.npz").mkdir(parents=True)
    (out / "checkpoint.npz" / "user_data.txt").write_text("keep\n")
    for flag in ("--force", "--resume"):
        assert main(["simulate", *DRAFT, "--set", "max_time_s=1", flag, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "checkpoint.npz" in err[0], err
        assert (out / "checkpoint.npz" / "user_data.txt").read_text() == "keep\n"


def test_a_checkpoint_put_alone_into_a_new_folder_is_still_resumed(tmp_path, capsys):
    src = _checkpoint(tmp_path / "elsewhere" / "checkpoint.npz", adhesion_pN=20.0)
    out = tmp_path / "new"
    out.mkdir()
    (out / "checkpoint.npz").write_bytes(src.read_bytes())
    assert main(["simulate", *DRAFT, "--set", "adhesion_pN=20", "--set", "max_time_s=1.5", "--resume",
                 "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["resumed_from_t_s"] > 0.5


def _altered(src: Path, dst: Path, **changes) -> Path:
    """A copy of checkpoint ``src`` at ``dst`` with fields of its state changed (its settings kept)."""
    from dataclasses import replace

    from cellwet.sim.run import read_checkpoint, save_checkpoint

    state, record, settings = read_checkpoint(src)
    dst.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(dst, replace(state, **{k: (v(state) if callable(v) else v) for k, v in changes.items()}),
                    record, settings=settings)
    return dst


@pytest.mark.parametrize("changes, why", [
    (dict(t_s="abc"), "its clock t = 'abc' s is not its"),
    (dict(t_s=-5.0), "its clock t = -5.0 s is not its"),
    (dict(t_s=1e9), "its clock t = 1000000000.0 s is not its"),
    (dict(step=-1), "its step -1 is not a whole number >= 0"),
    (dict(ux=lambda s: np.zeros((10, 10))), "ux has the shape (10, 10), expected the grid's"),
    (dict(phi=lambda s: np.full_like(s.phi, np.nan)), "phi has values that are not finite"),
    (dict(phi=lambda s: s.phi.astype(np.int64)), "phi is of type int64, expected real floats"),
    (dict(phi=lambda s: np.zeros_like(s.phi)), "phi is at most 0: there is no cell in it"),
    (dict(frame_offset_um=float("nan")), "its frame_offset_um nan is not a finite number"),
    (dict(sweep_step=10 ** 6), "its sweep_step 1000000 is not a step of the face sweep's"),
])
def test_a_checkpoint_whose_fields_no_run_writes_is_refused_naming_it(tmp_path, capsys, changes, why):
    # each a real checkpoint with one field changed: resumed, they raised inside the step or, worse,
    # gave a summary with rc 0 (a speed 10x off from t = -5 s; NaN fields written as the result)
    src = _checkpoint(tmp_path / "src" / "checkpoint.npz", adhesion_pN=20.0)
    out = tmp_path / "o"
    ck = _altered(src, out / "checkpoint.npz", **changes)
    before = ck.read_bytes()
    for limit in ("1", "5"):  # the written run's limit, and a longer one
        assert main(["simulate", *DRAFT, "--set", "adhesion_pN=20", "--set", f"max_time_s={limit}", "--resume",
                     "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"checkpoint {ck}: " in err[0] and why in err[0], err
        assert "no run of these settings writes" in err[0]
        assert sorted(p.name for p in out.iterdir()) == ["checkpoint.npz"] and ck.read_bytes() == before


def test_an_interrupted_run_says_where_its_checkpoint_is_kept(tmp_path, monkeypatch, capsys):
    import cellwet.workflows.simulate as ws

    def interrupted(model, state, observers, record):
        ck = next(o for o in observers if type(o).__name__ == "Checkpoint")
        ck.path.write_bytes(b"a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(ws, "run", interrupted)
    out = tmp_path / "o"
    try:
        main(["simulate", *DRAFT, "--set", "max_time_s=5", "--out", str(out)])
    except KeyboardInterrupt:
        pass
    err = capsys.readouterr().err
    assert f"interrupted; its checkpoint is kept in {out} (continue it with --resume --out {out})" in err
    assert (out / "checkpoint.npz").read_bytes() == b"a checkpoint"


def test_a_checkpoint_linked_or_beside_a_ds_store_in_a_new_folder_is_still_resumed(tmp_path):
    src = _checkpoint(tmp_path / "elsewhere" / "checkpoint.npz", adhesion_pN=20.0)
    out = tmp_path / "new"
    out.mkdir()
    (out / "checkpoint.npz").symlink_to(src)
    (out / ".DS_Store").write_bytes(b"\0")
    assert main(["simulate", *DRAFT, "--set", "adhesion_pN=20", "--set", "max_time_s=1.5", "--resume",
                 "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["resumed_from_t_s"] > 0.5
    assert src.is_file()  # the link went with the folder it was in, never what it points to
