"""Run a scene and write what ``cellwet simulate`` promises (DESIGN.md):

``summary.json`` (speed, effective height, lengths, contact angle, steady flag, provenance),
``timeseries.csv``, ``fields.npz`` (final phi, u, chi and the grid) and ``shape.png``.
"""

from __future__ import annotations

import io
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cellwet import CellwetError
from cellwet.outputs import (atomic_write_bytes, prepare_out_dir, provenance, save_figure,
                             write_csv, write_json)
from cellwet.sim import observables as obs
from cellwet.sim.model import CellModel, State
from cellwet.sim.run import (RunRecord, SimulationError, default_observers, load_checkpoint, run,
                             window_speed)
from cellwet.sim.scene import Scene


def summarise(model: CellModel, state: State, record: RunRecord, scene: Scene) -> dict[str, Any]:
    """The summary of a finished run. The speed is the mean over the last steady window (whole
    periods of an oscillating protrusion or a face sweep); with a face sweep H_eff, the length
    and the contact lengths are means over that window's samples too, else the final state's."""
    p, n, g, geo = model.params, model.numerics, model.grid, model.geometry_of(state)
    last = record.samples[-1]
    t = state.t_s
    w = min(n.steady_window_s, t)
    per = model.averaging_period_s
    if per is not None:
        w = per * max(1, int(min(n.steady_window_s, t) / per + 1e-2))
    speed = window_speed(record.samples, t - w, t) if w > 0 else float("nan")
    static = not p.active
    angle: dict[str, Any] = {}
    if static:
        angle = obs.contact_angle(state.phi, g, geo.bottom_y_um, margin_um=p.interface_width_um)
    height = obs.effective_height(state.phi, g, geo.chi_cells)
    half1 = window_speed(record.samples, t - w, t - w / 2) if w > 0 else float("nan")
    half2 = window_speed(record.samples, t - w / 2, t) if w > 0 else float("nan")
    wsum = float(state.phi.sum())
    flow_cf = float((state.phi * (state.ux - speed)).sum() / wsum) if wsum > 0 else float("nan")
    prof = obs.vertical_flow_profile(state.phi, state.ux - speed, g, geo.chi_cells)
    rows = (np.where(geo.chi < 0.5, state.phi, 0).max(axis=1) > 0.5)
    shear = float((prof[rows].max() - prof[rows].min()) / prof[rows].max()) if rows.any() and prof[rows].max() > 0 else float("nan")
    c_bot = obs.contact_length(state.phi, g, geo.bottom_y_um)
    c_top = None if geo.top_y_um is None else obs.contact_length(state.phi, g, geo.top_y_um)
    length = obs.cell_length(state.phi, g, geo.chi_cells)
    shape_window = 0.0
    window = [s for s in record.samples if s.t_s > t - w + 1e-9]
    if model.sweep_steps and w > 0 and window:
        shape_window = w
        height, length, c_bot = (float(np.mean([getattr(s, k) for s in window])) for k in (
            "effective_height_um", "cell_length_um", "contact_length_bottom_um"))
        if c_top is not None:
            c_top = float(np.mean([s.contact_length_top_um for s in window]))
    return {
        "scene": scene.name,
        "speed_um_per_s": speed,
        "speed_um_per_min": speed * 60.0,
        "effective_height_um": height,
        "cell_length_um": length,
        "area_um2": g.integrate(state.phi),
        "cell_pieces": obs.count_pieces(state.phi),
        "contact_length_bottom_um": c_bot,
        "contact_length_top_um": c_top,
        # the model's counterpart of the experiment's area_ratio_bottom_over_top
        "contact_ratio_bottom_over_top": (None if not c_top else c_bot / c_top),
        "contact_angle_deg": angle.get("contact_angle_deg") if static else None,
        "cap_height_um": angle.get("height_um") if static else None,
        "cap_base_length_um": angle.get("base_length_um") if static else None,
        "steady": bool(record.steady),
        "stop_reason": record.stop_reason,
        "speed_window_s": w,
        "shape_window_s": shape_window,
        "speed_scatter_um_per_s": abs(half2 - half1),
        "mean_flow_in_cell_frame_um_per_s": flow_cf,
        "shear_variation": shear,
        "sim_time_s": t,
        "steps": state.step,
        "wall_s": record.wall_s,
        "max_area_drift": record.max_area_drift,
        "stokes_iterations_per_step": record.stokes_iterations_total / max(state.step, 1),
        "stokes_unconverged_steps": record.stokes_unconverged_steps,
        "last_stokes_residual": last.stokes_residual,
        "preset": scene.preset,
        "scene_source": scene.source,
        "params": p.to_dict(),
        "numerics": n.to_dict(),
        **provenance(),
    }


def timeseries_frame(record: RunRecord):
    import pandas as pd

    df = pd.DataFrame([asdict(s) for s in record.samples])
    first = ["t_s", "x_c_um", "speed_um_per_s", "area_um2", "effective_height_um"]
    return df[first + [c for c in df.columns if c not in first]]


def plot_shape(model: CellModel, state: State, title: str = ""):
    """The cell (phi colour map, phi = 1/2 outline) with the flow phi*u as arrows, to scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g, geo = model.grid, model.geometry_of(state)
    fig, ax = plt.subplots(figsize=(8, 8 * g.ly_um / g.lx_um + 1.0))
    ext = (0, g.lx_um, 0, g.ly_um)
    ax.imshow(state.phi, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
    ax.contour(g.X, g.Y, state.phi, levels=[0.5], colors="k", linewidths=1.2)
    ax.contour(g.X, g.Y, geo.chi, levels=[0.5], colors="w", linewidths=1.0, linestyles="--")
    step = max(1, g.nx // 32)
    sl = (slice(None, None, step), slice(None, None, step))
    ax.quiver(g.X[sl], g.Y[sl], (state.phi * state.ux)[sl], (state.phi * state.uy)[sl],
              color="r", scale_units="xy", angles="xy")
    ax.set_xlabel("x (um, co-moving box)")
    ax.set_ylabel("y (um)")
    ax.set_aspect("equal")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def simulate_scene(scene: Scene, out: str | Path, *, force: bool = False, resume: bool = False,
                   progress: bool = True) -> dict[str, Any]:
    """Run a scene to steady state (or its time limit) and write the outputs to ``out``.

    A fresh run writes into a staged folder moved into place at the end (a stopped run's
    diagnosis too); ``resume`` continues in place from ``out/checkpoint.npz``."""
    from cellwet.outputs import OutDir
    from cellwet.sim.params import check_memory, check_run_length

    check_run_length(scene.numerics)
    check_memory(scene.numerics)
    if resume:
        return _simulate_into(scene, prepare_out_dir(out, force=force, resume=True), resume=True,
                              progress=progress, shown=Path(out))
    # kept: a stopped run's diagnosis, and an interrupted run's checkpoint (to --resume from)
    with OutDir(out, force=force, command="simulate", keep_on=(SimulationError,),
                keep_if=lambda tmp: (tmp / "checkpoint.npz").exists()) as tmp:
        return _simulate_into(scene, tmp, resume=False, progress=progress, shown=Path(out))


def _simulate_into(scene: Scene, out: Path, *, resume: bool, progress: bool, shown: Path) -> dict[str, Any]:
    import matplotlib.pyplot as plt

    model = CellModel(scene.params, scene.numerics)
    ckpt = out / "checkpoint.npz"
    state = record = None
    if resume and ckpt.exists():
        try:
            import zipfile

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
    atomic_write_bytes(out / "fields.npz", _fields_npz(model, state))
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
    import matplotlib.pyplot as plt

    state, record = exc.state, exc.record
    if state is None or record is None:
        return []
    write_csv(out / "timeseries.csv", timeseries_frame(record))
    atomic_write_bytes(out / "fields_at_stop.npz", _fields_npz(model, state))
    written = ["timeseries.csv", "fields_at_stop.npz"]
    if np.isfinite(state.phi).all() and np.isfinite(state.ux).all() and np.isfinite(state.uy).all():
        fig = plot_shape(model, state, f"stopped: {str(exc).split(';')[0]}"[:90])
        save_figure(fig, out / "shape_at_stop.png", dpi=110)
        plt.close(fig)
        written.append("shape_at_stop.png")
    return written


def _fields_npz(model: CellModel, state: State) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, phi=state.phi, ux=state.ux, uy=state.uy,
                        chi=np.ascontiguousarray(model.geometry_of(state).chi),
                        x_um=model.grid.x, y_um=model.grid.y,
                        frame_offset_um=state.frame_offset_um, t_s=state.t_s,
                        face_offset_um=model.face_offset_um(state))
    return buf.getvalue()


def run_scene(scene: Scene, start: State | None = None, *, fft=None
              ) -> tuple[CellModel, State, RunRecord, dict[str, Any]]:
    """Run a scene in memory (no files): for tests, sweeps and benchmarks. ``start`` continues
    from another run's final state (continuation; its clock is reset to 0); ``fft`` is the FFT
    backend (default scipy.fft). ``record.wall_s`` times the run loop alone."""
    from cellwet.sim.params import check_memory

    check_memory(scene.numerics)
    model = CellModel(scene.params, scene.numerics, fft=fft)
    t0 = time.perf_counter()
    if start is not None:
        if start.phi.shape != model.grid.shape:
            raise CellwetError(f"continuation: the start state is {start.phi.shape}, the grid {model.grid.shape}")
        start = State(start.phi.copy(), start.ux.copy(), start.uy.copy(),
                      sweep_step=start.sweep_step if model.sweep_steps else 0)
    state, record = run(model, start)
    record.wall_s = time.perf_counter() - t0
    return model, state, record, summarise(model, state, record, scene)
