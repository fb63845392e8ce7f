"""``cellwet simulate``: run a scene and write what DESIGN.md promises: ``summary.json`` (speed,
effective height, lengths, contact angle, steady flag, provenance), ``timeseries.csv``,
``fields.npz`` (final phi, u, chi and the grid) and ``shape.png``.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from cellwet import CellwetError
from cellwet.outputs import OutDir, atomic_write_bytes, prepare_out_dir, save_figure, write_csv, write_json
from cellwet.report.sim_plots import plot_shape
from cellwet.sim.model import CellModel
from cellwet.sim.params import check_memory, check_run_length
from cellwet.sim.results import fields_npz, summarise, timeseries_frame
from cellwet.sim.run import SimulationError, default_observers, load_checkpoint, run
from cellwet.sim.scene import Scene


def simulate_scene(scene: Scene, out: str | Path, *, force: bool = False, resume: bool = False,
                   progress: bool = True) -> dict[str, Any]:
    """Run a scene to steady state (or its time limit) and write the outputs to ``out``.

    A fresh run writes into a staged folder moved into place at the end (a stopped run's
    diagnosis too); ``resume`` continues in place from ``out/checkpoint.npz``. With ``force``
    over previous results, a run that stops (its diagnosis) or is interrupted (its checkpoint)
    leaves them as they are and goes beside them, to ``OUT.stopped``
    (:class:`cellwet.outputs.OutDir`); the message says where."""
    check_run_length(scene.numerics)
    check_memory(scene.numerics)
    if resume:
        with prepare_out_dir(out, force=force, resume=True) as outp:
            return _simulate_into(scene, outp, resume=True, progress=progress, shown=Path(out))
    # kept: a stopped run's diagnosis, and an interrupted run's checkpoint (to --resume from)
    od = OutDir(out, force=force, command="simulate", keep_on=(SimulationError,),
                keep_if=lambda tmp: (tmp / "checkpoint.npz").exists())
    try:
        with od as tmp:
            return _simulate_into(scene, tmp, resume=False, progress=progress, shown=od.partial_path)
    except SimulationError as exc:
        if od.committed_to is not None and od.committed_to != od.path:
            raise SimulationError(f"{exc}; the previous results in {out} are kept") from None
        raise
    except (KeyboardInterrupt, SystemExit):
        if od.committed_to is not None and od.committed_to != od.path:
            print(f"cellwet simulate: the previous results in {out} are kept; the interrupted run's "
                  f"checkpoint is in {od.committed_to} (continue it with --resume --out {od.committed_to})",
                  file=sys.stderr, flush=True)
        raise


def _simulate_into(scene: Scene, out: Path, *, resume: bool, progress: bool, shown: Path) -> dict[str, Any]:
    model = CellModel(scene.params, scene.numerics)
    ckpt = out / "checkpoint.npz"
    state = record = None
    if resume and ckpt.exists():
        try:
            with zipfile.ZipFile(ckpt) as z:  # checked first: np.load leaks the file on a bad one
                bad = z.testzip()
                if bad is not None or "meta.npy" not in z.namelist():
                    raise ValueError(f"member {bad or 'meta.npy'} is damaged or missing")
            state, record = load_checkpoint(ckpt)
        except Exception as exc:
            raise CellwetError(f"checkpoint {shown / ckpt.name}: corrupt or unreadable "
                               f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                               "delete it to start again, or run without --resume") from None
        if state.phi.shape != model.grid.shape:
            raise CellwetError(f"checkpoint {shown / ckpt.name}: grid {state.phi.shape} does not "
                               f"match the scene's {model.grid.shape}")
    observers = default_observers(model, progress=progress, checkpoint=ckpt, label=f"[{scene.name}] ")
    try:
        state, record = run(model, state, observers, record)
    except SimulationError as exc:
        written = write_stopped_run(out, model, exc)
        raise SimulationError(f"{exc} (written for diagnosis: {', '.join(written)} in {shown})") from None
    summary = summarise(model, state, record, scene)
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
