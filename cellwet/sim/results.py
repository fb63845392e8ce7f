"""What a run's files hold: the summary of a finished run (``summary.json``: speed, effective
height, lengths, contact angle, steady flag, provenance), its time series and its final fields
(``fields.npz``: phi, u, chi and the grid); :func:`run_scene` runs a scene in memory.
:mod:`cellwet.workflows.simulate` writes them for ``cellwet simulate``.
"""

from __future__ import annotations

import io
import sys
import time
from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd
import scipy

from cellwet import CellwetError
from cellwet.outputs import provenance
from cellwet.sim import observables as obs
from cellwet.sim.model import CellModel, State
from cellwet.sim.params import check_memory
from cellwet.sim.run import RunRecord, has_whole_period_halves, run, whole_period_window, window_speed
from cellwet.sim.scene import Scene


def summarise(model: CellModel, state: State, record: RunRecord, scene: Scene) -> dict[str, Any]:
    """The summary of a finished run. The speed is the mean over the last steady window (whole
    periods of an oscillating protrusion or a face sweep); with a face sweep H_eff, the length
    and the contact lengths are means over that window's samples too, else the final state's. A run
    that settled into a limit cycle (``record.period_s``) is summarised like a swept one, over whole
    pairs of its periods."""
    p, n, g, geo = model.params, model.numerics, model.grid, model.geometry_of(state)
    last = record.samples[-1]
    t = state.t_s
    # a limit cycle's window is whole pairs of its periods, like a periodic forcing's
    period = model.averaging_period_s if record.cycle_window_s is None else record.cycle_window_s
    w = whole_period_window(n.steady_window_s, t, period)
    speed = window_speed(record.samples, t - w, t) if w > 0 else float("nan")
    static = not p.active
    angle: dict[str, Any] = {}
    if static and geo.top_y_um is None:  # a cap on one substrate; a bridge has no such angle
        angle = obs.contact_angle(state.phi, g, geo.bottom_y_um, margin_um=p.interface_width_um)
    height = obs.effective_height(state.phi, g, geo.chi_cells)
    half1 = window_speed(record.samples, t - w, t - w / 2) if w > 0 else float("nan")
    half2 = window_speed(record.samples, t - w / 2, t) if w > 0 else float("nan")
    wsum = float(state.phi.sum())
    # the fields are the last step's: in a limit cycle the cell's frame is its speed at that step,
    # not the window's mean
    v_frame = (last.speed_um_per_s if record.period_s is not None and np.isfinite(last.speed_um_per_s)
               else speed)
    flow_cf = float((state.phi * (state.ux - v_frame)).sum() / wsum) if wsum > 0 else float("nan")
    rows = (np.where(geo.chi < 0.5, state.phi, 0).max(axis=1) > 0.5)
    # Fig. S6's (1/L) int |phi u_x| dx with the caption's lab-frame u_x, and in the cell's frame
    shear, shear_cf = (profile_variation(obs.vertical_flow_profile(state.phi, ux, g, geo.chi_cells), rows)
                       for ux in (state.ux, state.ux - v_frame))
    c_bot = obs.contact_length(state.phi, g, geo.bottom_y_um)
    c_top = None if geo.top_y_um is None else obs.contact_length(state.phi, g, geo.top_y_um)
    length = obs.cell_length(state.phi, g, geo.chi_cells)
    shape_window = 0.0
    window = [s for s in record.samples if s.t_s > t - w + 1e-9]
    if (model.sweep_steps or record.cycle_window_s is not None) and w > 0 and window:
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
        "contact_angle_at_face_deg": angle.get("contact_angle_at_face_deg") if static else None,
        "contact_line_y_um": angle.get("contact_line_y_um") if static else None,
        "cap_height_um": angle.get("height_um") if static else None,
        "cap_base_length_um": angle.get("base_length_um") if static else None,
        "steady": bool(record.steady),
        "stop_reason": record.stop_reason,
        "speed_window_s": w,
        "shape_window_s": shape_window,
        # halves of whole periods only (a run shorter than two periods has none)
        "speed_scatter_um_per_s": (abs(half2 - half1) if has_whole_period_halves(w, period) else None),
        # "fixed": speed and shape settled; "periodic": a limit cycle of period_s whose means settled
        # (its speed swings by speed_peak_to_peak_um_per_s within the window); None: not steady
        "steady_kind": (None if not record.steady else "periodic" if record.period_s is not None else "fixed"),
        "period_s": record.period_s,
        "speed_peak_to_peak_um_per_s": (
            float(np.nanmax(sp) - np.nanmin(sp))
            if (sp := [s.speed_um_per_s for s in window if np.isfinite(s.speed_um_per_s)]) else None),
        "mean_flow_in_cell_frame_um_per_s": flow_cf,
        "shear_variation": shear,
        "shear_variation_cell_frame": shear_cf,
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
        # the step's implementation (CellModel kernel; they agree to round-off) and its libraries
        "kernel": model.kernel,
        # numba's version where it ran (imported by the compiled step; no import for the others)
        **provenance(scipy=scipy.__version__,
                     numba=getattr(sys.modules.get("numba"), "__version__", None)),
    }


def profile_variation(profile: np.ndarray, rows: np.ndarray) -> float:
    """(max - min) / max of a vertical profile over the cell's rows (NaN without any)."""
    if not rows.any() or profile[rows].max() <= 0:
        return float("nan")
    return float((profile[rows].max() - profile[rows].min()) / profile[rows].max())


def timeseries_frame(record: RunRecord):
    df = pd.DataFrame([asdict(s) for s in record.samples])
    first = ["t_s", "x_c_um", "speed_um_per_s", "area_um2", "effective_height_um"]
    return df[first + [c for c in df.columns if c not in first]]


def fields_npz(model: CellModel, state: State) -> bytes:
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
