"""``cellwet simulate``: run a scene and write what DESIGN.md promises: ``summary.json`` (speed,
effective height, lengths, contact angle, steady flag, provenance), ``timeseries.csv``,
``fields.npz`` (final phi, u, chi and the grid) and ``shape.png``.
"""

from __future__ import annotations

import json
import math
import sys
import zipfile
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cellwet import CellwetError
from cellwet.outputs import (OutDir, atomic_write_bytes, claim, json_text, release_lock, save_figure, write_csv,
                             write_json)
from cellwet.report.sim_plots import plot_shape
from cellwet.sim.model import CellModel
from cellwet.sim.params import check_memory, check_run_length
from cellwet.sim.results import fields_npz, summarise, timeseries_frame
from cellwet.sim.run import PHI_GUARD, SimulationError, default_observers, read_checkpoint, run
from cellwet.sim.scene import Scene


class StoredSummary(dict):
    """The summary of a run that had finished before: what ``--resume`` of a finished output
    folder returns (nothing was run, nothing written)."""


CHECKPOINT = "checkpoint.npz"


def simulate_scene(scene: Scene, out: str | Path, *, force: bool = False, resume: bool = False,
                   progress: bool = True, checkpoint_every_s: float = 20.0) -> dict[str, Any]:
    """Run a scene to steady state (or its time limit) and write the outputs to ``out``.

    A run writes into a staged folder moved into place at the end (a stopped run's diagnosis
    too), with a checkpoint every ``checkpoint_every_s`` of model time. ``resume`` continues from
    the newest checkpoint: ``out/checkpoint.npz`` (an interrupted run's) or the one in the
    staging folder of a run that was killed (``.OUT.cellwet-tmp-*``, its owner process dead),
    with a line saying from where and when (or that there is none: it starts at t = 0). Only a
    checkpoint that records this run's settings is continued: the newest such one; when there is
    none, the newest checkpoint's reason is the refusal (other settings, corrupt, or no settings
    recorded: an earlier release's). A staging folder that records no owner is never continued. A
    finished ``out`` is never rerun by ``resume``: with the same settings its summary is
    returned (:class:`StoredSummary`) with a line saying so; with other settings it is refused
    (``--force`` reruns). With ``force`` over previous results, a run that stops (its diagnosis)
    or is interrupted (its checkpoint) leaves them as they are and goes beside them, to
    ``OUT.stopped`` (:class:`cellwet.outputs.OutDir`); the message says where."""
    check_run_length(scene.numerics)
    check_memory(scene.numerics)
    if not (math.isfinite(checkpoint_every_s) and checkpoint_every_s > 0):
        raise CellwetError(f"--checkpoint-every-s: expected a finite positive number of seconds, got "
                           f"{checkpoint_every_s!r}")
    # kept: a stopped run's diagnosis, and an interrupted run's checkpoint (to --resume from); the
    # check reads each candidate, and the one adopted is not read again (the lock holds it meanwhile)
    read: dict[Path, tuple] = {}
    od = OutDir(out, force=force, command="simulate", keep_on=(SimulationError,),
                keep_if=lambda tmp: (tmp / CHECKPOINT).exists(), resume=resume, adopt=(CHECKPOINT,),
                adopt_check=lambda _name, f: _checkpoint_refusal(f, scene, read))
    if resume:
        lock = claim(out)  # held over the check and the run: the finished folder cannot change meanwhile
        try:
            if not force and (Path(out) / "summary.json").exists():
                return _finished(scene, Path(out))
            return _run_staged(scene, od, out, progress=progress, checkpoint_every_s=checkpoint_every_s,
                               read=read)
        finally:
            release_lock(lock)
    return _run_staged(scene, od, out, progress=progress, checkpoint_every_s=checkpoint_every_s, read=read)


def _run_staged(scene: Scene, od: OutDir, out, *, progress: bool, checkpoint_every_s: float,
                read: dict) -> dict[str, Any]:
    try:
        with od as tmp:
            return _simulate_into(scene, tmp, od=od, progress=progress, checkpoint_every_s=checkpoint_every_s,
                                  read=read)
    except SimulationError as exc:
        if od.committed_to is not None and od.committed_to != od.path:
            raise SimulationError(f"{exc}; the previous results in {out} are kept") from None
        raise
    except (KeyboardInterrupt, SystemExit):
        if od.committed_to is not None and od.committed_to != od.path:
            print(f"cellwet simulate: the previous results in {out} are kept; the interrupted run's "
                  f"checkpoint is in {od.committed_to} (continue it with --resume --out {od.committed_to})",
                  file=sys.stderr, flush=True)
        elif od.committed_to is not None:
            print(f"cellwet simulate: interrupted; its checkpoint is kept in {out} (continue it with --resume "
                  f"--out {out})", file=sys.stderr, flush=True)
        raise


def _settings(params: dict, numerics: dict) -> dict:
    return json.loads(json_text({"params": params, "numerics": numerics}))


def _differences(have: dict, want: dict, *, ignore: tuple[str, ...] = ()) -> list[str]:
    """``key: THERE there, HERE here`` for each parameter or numerics key that differs."""
    out = []
    for part in ("params", "numerics"):
        a, b = have.get(part) or {}, want.get(part) or {}
        for k in sorted(set(a) | set(b)):
            if k not in ignore and a.get(k) != b.get(k):
                out.append(f"{k} {a.get(k, 'unset')} there, {b.get(k, 'unset')} here")
    return out


def _finished(scene: Scene, out: Path) -> StoredSummary:
    """``--resume`` of a folder holding a finished run: its summary when it is of these settings
    (nothing is rerun), else a refusal naming what differs."""
    f = out / "summary.json"
    try:
        s = json.loads(f.read_text(encoding="utf-8"))
        if not isinstance(s, dict):
            raise ValueError("not a JSON object")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CellwetError(f"output folder {out}: holds {f.name}, unreadable ({type(exc).__name__}); "
                           "--resume never replaces a finished run: pass --force to run it again") from None
    diff = _differences(_settings(s.get("params"), s.get("numerics")),
                        _settings(scene.params.to_dict(), scene.numerics.to_dict()))
    if diff:
        raise CellwetError(f"output folder {out}: holds a finished run of other settings "
                           f"({'; '.join(diff[:3])}{'; ...' if len(diff) > 3 else ''}); --resume never "
                           "replaces a finished run: pass --force to replace it, or choose another --out")
    print(f"cellwet simulate: {out} holds this run, finished (t = {_t(s.get('sim_time_s'))} s); "
          "nothing to resume, nothing rerun (--force runs it again)", file=sys.stderr, flush=True)
    return StoredSummary(s)


def _t(v) -> str:
    try:
        return f"{float(v):.1f}"
    except (TypeError, ValueError):
        return "?"


def _simulate_into(scene: Scene, out: Path, *, od: OutDir, progress: bool,
                   checkpoint_every_s: float, read: dict) -> dict[str, Any]:
    model = CellModel(scene.params, scene.numerics)
    ckpt = out / CHECKPOINT
    state = record = None
    resumed_from = None
    if od.resume:
        src = od.adopted.get(CHECKPOINT)
        if src is None:
            print(f"cellwet simulate: --resume: no checkpoint in {od.path} nor in a staging folder of a "
                  "killed run beside it; starting at t = 0", file=sys.stderr, flush=True)
        else:
            state, record = read[src] if src in read else _read_checked(ckpt, src, scene)
            resumed_from = state.t_s
            print(f"cellwet simulate: resuming from {src} at t = {state.t_s:.2f} s (step {state.step})",
                  file=sys.stderr, flush=True)
    observers = default_observers(model, progress=progress, checkpoint=ckpt, label=f"[{scene.name}] ",
                                  checkpoint_every_s=checkpoint_every_s)
    try:
        state, record = run(model, state, observers, record)
    except SimulationError as exc:
        written = write_stopped_run(out, model, exc)
        raise SimulationError(f"{exc} (written for diagnosis: {', '.join(written)} in "
                              f"{od.partial_path})") from None
    summary = summarise(model, state, record, scene)
    summary["resumed_from_t_s"] = resumed_from
    write_csv(out / "timeseries.csv", timeseries_frame(record))
    atomic_write_bytes(out / "fields.npz", fields_npz(model, state))
    fig = plot_shape(model, state, f"{scene.name}: v = {summary['speed_um_per_s']:.4g} um/s, "
                                   f"H_eff = {summary['effective_height_um']:.3g} um")
    save_figure(fig, out / "shape.png", dpi=110)
    plt.close(fig)
    write_json(out / "summary.json", summary)
    if ckpt.exists() and record.stop_reason:
        ckpt.unlink()
    return summary


def _checkpoint_refusal(ckpt: Path, scene: Scene, read: dict) -> str | None:
    """Why checkpoint ``ckpt`` cannot be continued as a run of ``scene`` (one line naming it), or
    None when it can (its state and samples then kept in ``read[ckpt]``)."""
    try:
        read[ckpt] = _read_checked(ckpt, ckpt, scene)
    except CellwetError as exc:
        return str(exc)
    return None


def _read_checked(ckpt: Path, shown: Path, scene: Scene):
    """The state and record of checkpoint ``ckpt`` (found at ``shown``), refused in one line
    naming it when it is damaged, records no settings, is of other settings, or holds fields or a
    clock that no run of these settings writes (:func:`_check_contents`)."""
    try:
        with zipfile.ZipFile(ckpt) as z:  # checked first: np.load leaks the file on a bad one
            bad = z.testzip()
            if bad is not None or "meta.npy" not in z.namelist():
                raise ValueError(f"member {bad or 'meta.npy'} is damaged or missing")
        state, record, written_by = read_checkpoint(ckpt)
    except Exception as exc:
        raise CellwetError(f"checkpoint {shown}: corrupt or unreadable "
                           f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                           "delete it to start again, or run without --resume") from None
    if written_by is None:
        # an earlier release's: nothing says whose run it is, so it is never taken for this one
        raise CellwetError(f"checkpoint {shown}: records no settings (an earlier release wrote it), so "
                           "it cannot be checked to be this run's; --force without --resume starts fresh")
    # a longer or shorter time limit continues the same run; anything else is another run
    diff = _differences(_settings(written_by.get("params"), written_by.get("numerics")),
                        _settings(scene.params.to_dict(), scene.numerics.to_dict()),
                        ignore=("max_time_s",))
    if diff:
        raise CellwetError(f"checkpoint {shown}: written by a run of other settings "
                           f"({'; '.join(diff[:3])}{'; ...' if len(diff) > 3 else ''}); resume it with "
                           "the same --preset and --set, or run without --resume")
    _check_contents(state, record, shown, scene)
    return state, record


def _check_contents(state, record, shown: Path, scene: Scene) -> None:
    """Refuse, in one line naming the checkpoint, what a run of ``scene`` never writes: fields of
    another grid or type, values that are not finite, phi outside the run's guard [-0.5, 1.5] or
    with no cell in it, a clock that is not ``step`` steps of ``dt_s``, a face-sweep step outside
    its period, samples out of time order or after the state."""
    n = scene.numerics
    shape = (n.ny, n.nx)

    def refuse(what: str):
        raise CellwetError(f"checkpoint {shown}: {what}, which no run of these settings writes; delete "
                           "it to start again, or run without --resume")

    for name in ("phi", "ux", "uy"):
        a = getattr(state, name)
        if not (isinstance(a, np.ndarray) and np.issubdtype(a.dtype, np.floating)):
            refuse(f"{name} is of type {getattr(a, 'dtype', type(a).__name__)}, expected real floats")
        if a.shape != shape:
            refuse(f"{name} has the shape {a.shape}, expected the grid's {shape}")
        if not np.isfinite(a).all():
            refuse(f"{name} has values that are not finite")
    lo, hi = float(state.phi.min()), float(state.phi.max())
    if lo < PHI_GUARD[0] or hi > PHI_GUARD[1]:
        refuse(f"phi spans [{lo:.3g}, {hi:.3g}], outside the run's guard [{PHI_GUARD[0]:g}, {PHI_GUARD[1]:g}]")
    if hi < 0.5:
        refuse(f"phi is at most {hi:.3g}: there is no cell in it")
    t, step = state.t_s, state.step
    if not (isinstance(step, int) and not isinstance(step, bool) and step >= 0):
        refuse(f"its step {step!r} is not a whole number >= 0")
    if not (isinstance(t, (int, float)) and math.isfinite(t)
            and abs(t - step * n.dt_s) <= 1e-6 * max(1.0, abs(t)) + 1e-3 * n.dt_s):
        refuse(f"its clock t = {t!r} s is not its {step} steps of dt_s = {n.dt_s:g} s")
    for name in ("frame_offset_um", "x_c_lab_um"):
        v = getattr(state, name)
        if not (v is None and name == "x_c_lab_um") and not (isinstance(v, (int, float)) and math.isfinite(v)):
            refuse(f"its {name} {v!r} is not a finite number")
    steps = n.face_sweep_steps
    if not (isinstance(state.sweep_step, int) and 0 <= state.sweep_step < max(steps, 1)):
        refuse(f"its sweep_step {state.sweep_step!r} is not a step of the face sweep's {max(steps, 1)}")
    times = [smp.t_s for smp in record.samples]
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in times) or \
            any(b < a for a, b in zip(times, times[1:])) or (times and times[-1] > t + 1e-9):
        refuse("its samples are not in time order up to the state's time")
    drift = record.max_area_drift
    if not (isinstance(drift, (int, float)) and math.isfinite(drift) and drift >= 0):
        refuse(f"its max_area_drift {drift!r} is not a finite number >= 0")


def write_stopped_run(out: Path, model: CellModel, exc: SimulationError) -> list[str]:
    """What a stopped run leaves for diagnosis: its samples up to the stop (``timeseries.csv``),
    the fields the guards saw last (``fields_at_stop.npz``: the step that stopped it, or the one
    before when the step itself raised) and, when they are finite, their
    picture (``shape_at_stop.png``). No ``summary.json``: there is no result to summarise."""
    state, record = exc.state, exc.record
    if state is None or record is None:
        return []
    write_csv(out / "timeseries.csv", timeseries_frame(record))
    atomic_write_bytes(out / "fields_at_stop.npz", fields_npz(model, state))
    written = ["timeseries.csv", "fields_at_stop.npz"]
    if np.isfinite(state.phi).all() and np.isfinite(state.ux).all() and np.isfinite(state.uy).all():
        fig = plot_shape(model, state, f"stopped: {str(exc).split(';')[0]}"[:90])
        save_figure(fig, out / "shape_at_stop.png", dpi=110)
        plt.close(fig)
        written.append("shape_at_stop.png")
    return written
