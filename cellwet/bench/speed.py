"""The simulator's speed (issue 20): ``cellwet bench --suite profile`` and ``--suite speed``.

``profile``: where the time of one ``standard`` step goes (one substrate and the 6 um chamber),
phase by phase, with the number of FFTs a step makes and their floor: the time of those
transforms alone, replayed with the same shapes and batching in the same process. The three
kernels are profiled (``compiled``, the default, ``fused`` and ``plain``, the step written term by
term; :class:`cellwet.sim.model.CellModel`).

``speed``: each of issue 20's targets with its verdict, from one run that times the ``paper``
preset beside the others (wall time and the process's peak resident memory, each case in a fresh
process, one at a time):

* per step: the default (compiled) ``standard`` step within 3x its FFT floor;
* steady state: the one-substrate ``standard`` run (A = 20 pN) from the initial cap to the
  steady-state rule, within 1% of the reference speed (under the default reading, `accurate`'s
  0.02997 um/s, docs/validation.md; the refined-rows 0.1833 um/s of docs/performance.md was the
  reading ``printed``'s) at >= 400x less wall time than ``paper`` needs for 216 s of model time
  (``paper`` is timed over a short window and scaled, its wall time per simulated second being
  constant after the first steps);
* the Fig. 2 sweep: its four ``standard`` runs (A = 10-40 pN, each to its steady state) through
  the sweep runner on 2 processes, as ``cellwet reproduce fig2 --jobs 2`` runs them, in under 2
  minutes of wall time (a fresh cache, so nothing is reused);
* the split of the steady run's error: the same run with the Stokes iteration converged
  (``stokes_tol`` 1e-4, :data:`STOKES_CONVERGED_CASE`; not in ``--quick``) gives the stopping
  rule's share, and the converged speed against the reference the grid's;
* options for the time to steady state, each against the run from the cap (equal accuracy: speed
  and H_eff within 0.1%): twice the time step throughout (``dt_s`` 0.04: other numerics, so its
  line against the reference is the one that counts), two stages, the approach at twice the time step
  (:func:`cellwet.sim.accelerate.run_two_stage`), the start from the steady state of a
  nearby run (A = 15 pN) and from a cap of the steady contact length, 22.5 um
  (:func:`cellwet.sim.accelerate.cap_start`), and the direct steady solve
  (:func:`cellwet.sim.newton.solve_travelling_wave`: a 60 s approach, then Newton-Krylov on phi;
  its map's Stokes iteration at a fixed count per step, the scene's own mean rounded: 1 at
  ``standard``) (these three not in ``--quick``).

``map``: Fig. 4a's 8 x 8 map within 15 minutes on 2 processes (fresh cache).

``matrix``: the readings matrix of issue 28's five readings (``unit``, ``printed``, ``printed-sum``,
``unit-max``, ``unit-symmetric``: :data:`MATRIX_READINGS`), every figure at ``standard``, as
``cellwet reproduce all --matrix FILE --jobs 2`` runs it with a fresh cache, within 20 minutes on 2
processes (issue 32), with the claims that hold under each reading.

``--quick`` shortens every run (a check that the suite runs, not a measurement of the targets).
"""

from __future__ import annotations

import resource
import sys
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet.outputs import atomic_write_text, prepare_out_dir, provenance, write_csv, write_json
from cellwet.sim import observables
from cellwet.sim.model import CellModel, State, compiled_step
from cellwet.sim.phasefield import PhiDerivatives, phi_rate
from cellwet.sim.run import default_observers, run
from cellwet.sim.scene import build_scene

SCENES = {"single": ("single_substrate", {"adhesion_pN": 20.0}),
          "chamber": ("chamber", {"chamber_height_um": 6.0})}
# under the default reading (eta_a = 250 pN, bands summed): `accurate`'s steady speed at A = 20 pN
# (docs/validation.md, "The default reading: standard against accurate"); under the reading `printed`
# the refined-rows reference was 0.1833 um/s and the run from the cap took 175 s
REFERENCE_SPEED_UM_PER_S = 0.02997
# the same `accurate` run with its Stokes iteration converged (stokes_tol 1e-4, at most 200 sweeps
# per step; cellwet simulate single_substrate --preset accurate --set stokes_tol=1e-4 --set
# stokes_max_iter=200): the split of the error below (docs/performance.md)
REFERENCE_CONVERGED_UM_PER_S = 0.030032
MODEL_TIME_S = 216.0  # the model time of one steady `standard` run from the cap (cellwet simulate single_substrate)
TARGET_SPEEDUP = 400.0
TARGET_FLOOR_RATIO = 3.0
TARGET_SPEED_ERROR = 0.01
TARGET_FIG2_SWEEP_S = 120.0
TARGET_MAP_SWEEP_S = 900.0  # Fig. 4a's map, 8 x 8 runs at standard, on 2 processes
TARGET_MATRIX_S = 1200.0  # the five readings' matrix, every figure at standard, on 2 processes
# issue 28's readings: each of its two ambiguities both ways, and the chambers' two starts
MATRIX_READINGS = ("unit", "printed", "printed-sum", "unit-max", "unit-symmetric")
# the steady run with the Stokes iteration converged (stokes_tol 1e-4): not an option for speed,
# the split of standard-steady's error into the stopping rule's and the grid's
STOKES_CONVERGED_CASE = "stokes-converged-steady"
PROFILED_KERNELS = ("compiled", "fused", "plain")


def profiled_kernels() -> tuple:
    """:data:`PROFILED_KERNELS`, without ``compiled`` where numba does not import."""
    if compiled_step()[0] is None:
        return tuple(k for k in PROFILED_KERNELS if k != "compiled")
    return PROFILED_KERNELS


def _model(scene: str, preset: str, kernel: str, sets: dict | None = None) -> CellModel:
    name, base = SCENES[scene]
    sc = build_scene(name, preset_name=preset, sets={**base, **(sets or {})})
    return CellModel(sc.params, sc.numerics, kernel=kernel)


class _Recorder:
    """Wraps transform calls: counts the transforms and keeps (kind, shape) of each call."""

    def __init__(self):
        self.calls: list[tuple[str, tuple, tuple]] = []
        self.on = True

    def wrap(self, kind: str, fn):
        def call(a, *args):
            if self.on:
                self.calls.append((kind, a.shape, args))
            return fn(a, *args)
        return call

    def transforms(self) -> int:
        return sum(int(np.prod(shape[:-2])) if len(shape) > 2 else 1 for _, shape, _ in self.calls)


def _install(model: CellModel, rec: _Recorder) -> None:
    if model._fused is not None:
        k = model._fused
        k._r2c = rec.wrap("r2c", k._r2c)
        k._c2r = rec.wrap("c2r", k._c2r)
    else:
        fft = model.grid.fft

        class Counting:
            name = fft.name
            rfft2 = staticmethod(rec.wrap("r2c", fft.rfft2))
            irfft2 = staticmethod(rec.wrap("c2r", fft.irfft2))

        model.grid.fft = Counting()


def _replay(model: CellModel, calls, rng, repeats: int) -> float:
    """Seconds per step of the recorded transforms alone (same shapes, same batching)."""
    from cellwet.sim import kernel
    from cellwet.sim.grid import ScipyFFT

    g = model.grid
    # the fused steps call pocketfft directly, the plain one the public scipy.fft (its backend;
    # a fresh one, not the grid's, which _install wrapped)
    plain = ScipyFFT()
    r2c, c2r = ((kernel.r2c, kernel.c2r) if model._fused is not None else (plain.rfft2, plain.irfft2))
    inputs = []
    for kind, shape, args in calls:
        if kind == "r2c":
            inputs.append((kind, rng.normal(size=shape), args))
        else:
            inputs.append((kind, rng.normal(size=shape) + 1j * rng.normal(size=shape), args))
    t0 = time.perf_counter()
    for _ in range(repeats):
        for kind, a, _args in inputs:
            if kind == "r2c":
                r2c(a)
            else:
                c2r(a, g.shape)
    return (time.perf_counter() - t0) / repeats


def _phases_fused(model: CellModel, state: State, t: dict) -> State:
    """One fused step with each phase timed (the sequence of ``FusedStep.advance`` and
    ``CellModel.step``); returns the next state."""
    k, n, p = model._fused, model.numerics, model.params
    c = time.perf_counter
    t0 = c()
    phi = state.phi
    h, phi_x, phi_y, phi_xx, phi_xy, phi_yy = k.derivatives(phi)
    t1 = c()
    x_c = observables.centre_of_mass_x(phi, model.grid)
    geo, drag = model._phase(state)
    t2 = c()
    fx_hat, fy_hat, area = k.force_hat(state, phi, phi_x, phi_y, phi_xx, phi_yy, geo, x_c)
    t3 = c()
    res = k.solve(fx_hat, fy_hat, state.ux, state.uy, p.viscosity_pN_s_per_um * np.clip(phi, 0.0, None),
                  drag, tol=n.stokes_tol, max_iter=n.stokes_max_iter)
    t4 = c()
    x_lab = x_c + state.frame_offset_um
    frame_u = model.frame_velocity(state, x_lab)
    d = PhiDerivatives(phi_x, phi_y, phi_xx, phi_xy, phi_yy)
    rate = phi_rate(phi, d, res.ux - frame_u, res.uy, relaxation_um_per_s=p.relaxation_um_per_s,
                    interface_width_um=p.interface_width_um, floor=n.grad_floor)
    st = model.stepper
    shift = model._sweep_shift_hat if model.sweep_steps else None
    new_hat = h + st.filter * k._r2c(st.dt * rate)
    new_phi = k._c2r(new_hat if shift is None else shift * new_hat)
    t5 = c()
    new = State(new_phi, res.ux, res.uy, state.t_s + n.dt_s, state.step + 1,
                state.frame_offset_um + frame_u * n.dt_s, x_lab, state.sweep_step)
    model._advance_sweep(new)
    model._recentre(new, x_c)
    float(np.sqrt((res.ux ** 2 + res.uy ** 2).max()))
    t6 = c()
    for key, dt in (("phi derivatives (1 + 5 FFTs)", t1 - t0), ("centre of mass, sweep geometry", t2 - t1),
                    ("forces: terms and their spectra (5 FFTs)", t3 - t2),
                    ("Stokes iterations (2 + 10 per iteration FFTs)", t4 - t3),
                    ("phi rate and update (2 FFTs)", t5 - t4), ("state, recentring, max flow", t6 - t5)):
        t[key] = t.get(key, 0.0) + dt
    t["_iterations"] = t.get("_iterations", 0) + res.iterations
    return new


def profile_case(scene: str, *, preset: str = "standard", kernel: str = "auto", steps: int = 500,
                 warmup: int = 550, repeats: int = 3) -> dict:
    """Per-step timings of one scene and kernel: the whole step, the observers, the phases (fused
    only), the FFT count and floor and the step's allocation peak. ``warmup`` steps first (past
    the first face-sweep period, whose geometries are built once and cached)."""
    rng = np.random.default_rng(20)
    model = _model(scene, preset, kernel)
    state = model.initial_state()
    for _ in range(warmup):
        state, _ = model.step(state)
    rec = _Recorder()
    _install(model, rec)
    rec.on = False
    best = float("inf")
    its = 0
    for _ in range(repeats):  # the best of a few: timings on a shared machine are noisy
        s = state
        t0 = time.perf_counter()
        its = 0
        for _ in range(steps):
            s, info = model.step(s)
            its += info.stokes_iterations
        best = min(best, (time.perf_counter() - t0) / steps)
    # the observers of a run, per step (amortised over their intervals)
    obs = default_observers(model)
    from cellwet.sim.run import RunRecord
    record = RunRecord()
    for o in obs:
        o.start(model, state, record)
    s = state
    infos = []
    for _ in range(2 * steps):
        s, info = model.step(s)
        infos.append((s, info))
    for i, (s_, info) in enumerate(infos):
        if i == steps:  # the first half untimed: it imports what the observers use
            t0 = time.perf_counter()
        for o in obs:
            if s_.step % o.every == 0:
                o(model, s_, info, record)
    obs_s = (time.perf_counter() - t0) / steps
    # transforms per step: one step recorded, replayed alone
    rec.on = True
    rec.calls.clear()
    s2, info = model.step(state)
    rec.on = False
    floor_its = info.stokes_iterations
    floor = min(_replay(model, rec.calls, rng, 200) for _ in range(repeats))
    transforms = rec.transforms()
    calls = len(rec.calls)
    # the batched floor: the same transforms in one call per direction (no per-call overhead)
    n_r2c = sum(int(np.prod(sh[:-2])) for k_, sh, _ in rec.calls if k_ == "r2c")
    n_c2r = transforms - n_r2c
    ny, nx = model.grid.shape
    batched = [("r2c", (n_r2c, ny, nx), ()), ("c2r", (n_c2r, ny, nx // 2 + 1), ())]
    floor_batched = min(_replay(model, batched, rng, 200) for _ in range(repeats))
    # allocation: the peak of memory traced during one step
    tracemalloc.start()
    model.step(state)
    alloc_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    row = {"scene": scene, "preset": preset, "kernel": model.kernel, "grid": f"{model.grid.nx}x{model.grid.ny}",
           "step_ms": 1e3 * best, "observers_ms": 1e3 * obs_s,
           "stokes_iterations_per_step": its / steps,
           "fft_per_step": transforms, "fft_calls_per_step": calls, "fft_floor_iterations": floor_its,
           "fft_floor_ms": 1e3 * floor, "fft_floor_batched_ms": 1e3 * floor_batched,
           "step_over_floor": best / floor, "step_over_batched_floor": best / floor_batched,
           "alloc_peak_kb_per_step": alloc_peak / 1024.0, "phases": {}}
    if model.kernel == "fused":
        t: dict = {}
        s = state
        for _ in range(steps):
            s = _phases_fused(model, s, t)
        row["phases"] = {k: 1e3 * v / steps for k, v in t.items() if not k.startswith("_")}
    return row


def profile_table(rows: list[dict]) -> str:
    """A markdown table: per kernel and scene the step, observers, FFT floor and phases (ms)."""
    lines = ["| scene | kernel | grid | step ms | observers ms | Stokes its/step | FFTs/step (calls) | "
             "FFT floor ms, as called / batched | step / floor, as called / batched | alloc peak kB |",
             "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['kernel']} | {r['grid']} | {r['step_ms']:.3f} | "
                     f"{r['observers_ms']:.3f} | {r['stokes_iterations_per_step']:.2f} | "
                     f"{r['fft_per_step']} ({r['fft_calls_per_step']}) | {r['fft_floor_ms']:.3f} / "
                     f"{r['fft_floor_batched_ms']:.3f} | {r['step_over_floor']:.2f} / "
                     f"{r['step_over_batched_floor']:.2f} | {r['alloc_peak_kb_per_step']:.0f} |")
    out = "\n".join(lines)
    for r in rows:
        if r["phases"]:
            total = sum(r["phases"].values())
            out += (f"\n\nPhases of the fused step, {r['scene']} ({r['grid']}), ms per step "
                    f"(timed apart, {total:.3f} ms in all):\n\n| phase | ms | share |\n|---|---|---|\n")
            out += "\n".join(f"| {k} | {v:.3f} | {100 * v / total:.0f}% |" for k, v in r["phases"].items())
    return out


def _profile_job(job):
    scene, kernel, quick = job
    kw = dict(steps=20, warmup=10, repeats=1) if quick else {}
    row = profile_case(scene, kernel=kernel, **kw)
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def _fresh(fn, job, *, fresh: bool = True):
    """``fn(job)`` in a fresh process (clean timing and peak RSS), or here (``fresh=False``:
    ``--quick``, whose RSS is then this process's)."""
    if not fresh:
        return fn(job)
    with ProcessPoolExecutor(max_workers=1) as ex:
        return ex.submit(fn, job).result()


def run_profile_bench(out: str | Path, *, quick: bool = False, force: bool = False, stream=None) -> dict:
    """``cellwet bench --suite profile``: :func:`profile_case` for both scenes and kernels."""
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    rows = []
    for scene in ("single", "chamber"):
        for kernel in profiled_kernels():
            rows.append(_fresh(_profile_job, (scene, kernel, quick), fresh=not quick))
            print(f"profile {scene} {kernel}: {rows[-1]['step_ms']:.3f} ms/step", file=stream, flush=True)
    table = profile_table(rows)
    write_csv(outp / "profile.csv", pd.DataFrame([{k: v for k, v in r.items() if k != "phases"} for r in rows]))
    atomic_write_text(outp / "profile.md", f"# cellwet bench --suite profile{' --quick' if quick else ''}\n\n"
                      + table + "\n")
    write_json(outp / "run.json", provenance(command="bench --suite profile", quick=quick, rows=rows))
    return {"table": table, "rows": rows}


# --- the steady state ------------------------------------------------------------------------------
def steady_job(job):
    """A run to the steady-state rule (or a timed window): wall, model time, steady values, RSS."""
    from cellwet.sim.results import summarise

    label, scene, preset, kernel, sets, start_from = job
    name, base = SCENES[scene]
    sc = build_scene(name, preset_name=preset, sets={**base, **sets})
    start = None
    pre_wall = 0.0
    if isinstance(start_from, dict):  # the nearby run's steady state, computed here first (not timed)
        sc0 = build_scene(name, preset_name=preset, sets={**base, **sets, **start_from})
        m0 = CellModel(sc0.params, sc0.numerics, kernel=kernel)
        t0 = time.perf_counter()
        s0, _ = run(m0)
        pre_wall = time.perf_counter() - t0
        start = State(s0.phi.copy(), s0.ux.copy(), s0.uy.copy(),
                      sweep_step=s0.sweep_step if m0.sweep_steps else 0)
    if start_from == "newton":  # the travelling-wave solve: a 60 s approach, then Newton-Krylov on phi
        from cellwet.sim.newton import solve_travelling_wave

        model = CellModel(sc.params, sc.numerics)  # the solve's own (default) kernel, for the report
        res = solve_travelling_wave(sc, approach_s=60.0, fallback=False)
        sim_time = res["approach_s"] + res["map_evaluations"] * res["period_s"]
        phi = res["state"].phi
        return {"case": label, "scene": scene, "preset": preset, "kernel": model.kernel,
                "start": f"cap, 60 s approach, then Newton ({res['newton_iterations']} steps, "
                         f"{res['map_evaluations']} maps of {res['period_s']:g} s)",
                "wall_s": res["wall_s"], "sim_time_s": sim_time, "wall_s_per_sim_s": res["wall_s"] / sim_time,
                "steady": bool(res["converged"]), "speed_um_per_s": res["speed_um_per_s"],
                "effective_height_um": observables.effective_height(phi, model.grid, model.geometry.chi_cells),
                # the map's fixed count (cellwet.sim.newton.newton_numerics)
                "start_run_wall_s": 0.0, "stokes_iterations_per_step": float(res["stokes_iterations"]),
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    if start_from == "two-stage":
        from cellwet.sim.accelerate import run_two_stage

        model, state, record, info = run_two_stage(sc.params, sc.numerics, kernel=kernel)
        wall = info["wall_s"]
        sim_time = info["coarse_sim_time_s"] + state.t_s
        how = (f"two stages: {info['coarse_sim_time_s']:.0f} s at 2 dt "
               f"({info['coarse_wall_s']:.1f} s wall), then {state.t_s:.0f} s at dt")
    else:
        model = CellModel(sc.params, sc.numerics, kernel=kernel)
        if isinstance(start_from, tuple):  # ("cap", contact length): a flatter initial cap
            from cellwet.sim.accelerate import cap_start

            start = cap_start(model, contact_length_um=start_from[1])
        t0 = time.perf_counter()
        state, record = run(model, start)
        wall = time.perf_counter() - t0
        sim_time = state.t_s
        how = ("cap" if start_from is None else f"cap of contact length {start_from[1]:g} um"
               if isinstance(start_from, tuple) else f"steady state of {start_from}")
    record.wall_s = wall
    s = summarise(model, state, record, sc)
    return {"case": label, "scene": scene, "preset": preset, "kernel": model.kernel,
            "start": how,
            "wall_s": wall, "sim_time_s": sim_time, "wall_s_per_sim_s": wall / sim_time,
            "steady": bool(record.steady), "speed_um_per_s": s["speed_um_per_s"],
            "effective_height_um": s["effective_height_um"], "start_run_wall_s": pre_wall,
            "stokes_iterations_per_step": s["stokes_iterations_per_step"],
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def speed_cases(*, quick: bool) -> list[tuple]:
    """(label, scene, preset, kernel, sets, start_from) of the speed suite."""
    paper_window = 0.02 if quick else 2.0
    cap = {"max_time_s": 1.0} if quick else {}
    window = {"max_time_s": paper_window, "steady_window_s": 1e3}
    short = {"max_time_s": 0.4 if quick else 20.0, "steady_window_s": 1e3}
    # paper and standard on the same (default: compiled) kernel; the fused and plain ones beside
    cases = [("paper", "single", "paper", "auto", window, None),
             ("paper-plain", "single", "paper", "plain", window, None),
             ("standard-plain-window", "single", "standard", "plain", short, None),
             ("standard-fused-window", "single", "standard", "fused", short, None),
             ("standard-window", "single", "standard", "auto", short, None),
             ("standard-steady", "single", "standard", "auto", cap, None)]
    cases.append(("standard-steady-two-stage", "single", "standard", "auto", cap, "two-stage"))
    # twice standard's step (docs/performance.md, "The time step"): as close to accurate at Figs. 2-3
    cases.append(("standard-steady-dt0.04", "single", "standard", "auto", {**cap, "dt_s": 0.04}, None))
    if not quick:
        cases.append(("standard-steady-from-A15", "single", "standard", "auto", {},
                      {"adhesion_pN": 15.0}))
        # the same run with the Stokes iteration converged: the stopping rule's share of the error
        # (cellwet.bench.stokes_lag; docs/performance.md, "The Stokes stopping rule on the swept orbit")
        cases.append((STOKES_CONVERGED_CASE, "single", "standard", "auto",
                      {"stokes_tol": 1e-4, "stokes_max_iter": 200}, None))
        # the steady contact length itself (22.5 um): the best a flatter cap can do
        cases.append(("standard-steady-flat-cap", "single", "standard", "auto", {}, ("cap", 22.5)))
        # the direct steady solve (cellwet.sim.newton.solve_travelling_wave; issue 32: "Newton allowed")
        cases.append(("standard-steady-newton", "single", "standard", "auto", {}, "newton"))
    return cases


def timed_sweep(specs: list, *, quick: bool, jobs: int = 2, progress: bool = False) -> dict:
    """A figure's runs (Fig. 2's, :func:`cellwet.paper.figures.fig2_specs`, or Fig. 4a's map,
    given by the caller, since the benchmarks sit beside the paper's figures, not above them)
    through :func:`run_sweep` on ``jobs`` processes with a fresh cache, timed: ``wall_s``,
    ``runs``, ``steady`` (how many), ``max_sim_time_s``. ``quick``: 1 s of model time each."""
    import tempfile
    from dataclasses import replace

    from cellwet.sim.sweep import run_sweep

    if quick:
        specs = [replace(sp, sets=tuple(sorted({**dict(sp.sets), "max_time_s": 1.0}.items()))) for sp in specs]
    with tempfile.TemporaryDirectory(prefix="cellwet-sweep-") as cache:
        t0 = time.perf_counter()
        res = run_sweep(specs, Path(cache), jobs=jobs, progress=progress)
        wall = time.perf_counter() - t0
    return {"wall_s": wall, "runs": len(res), "jobs": jobs, "preset": specs[0].preset,
            "steady": sum(bool(r.get("steady")) for r in res),
            "max_sim_time_s": max(float(r.get("sim_time_s") or 0.0) for r in res)}


def verdicts(steady: pd.DataFrame, profile: list[dict], sweep: dict | None = None) -> list[str]:
    """One line per target: what was measured, the target, met or NOT met."""
    s = steady.set_index("case")
    lines = []
    if sweep is not None:
        ok = sweep["wall_s"] <= TARGET_FIG2_SWEEP_S and sweep["steady"] == sweep["runs"]
        lines.append(f"sweep, Fig. 2 ({sweep['runs']} {sweep['preset']} runs on {sweep['jobs']} processes, "
                     f"as `cellwet reproduce fig2 --jobs {sweep['jobs']}`): {sweep['wall_s']:.0f} s wall, "
                     f"{sweep['steady']} of {sweep['runs']} steady, the longest {sweep['max_sim_time_s']:.0f} s "
                     f"of model time (target {TARGET_FIG2_SWEEP_S:g} s, every run steady): "
                     + ("met" if ok else "NOT met"))
    # the target is the default step's: compiled, or fused where numba does not import
    default = "compiled" if any(r["kernel"] == "compiled" for r in profile) else "fused"
    for r in profile:
        if r["kernel"] == default and r["preset"] == "standard":
            ok = r["step_over_batched_floor"] <= TARGET_FLOOR_RATIO
            lines.append(f"per step, {r['scene']} standard {r['grid']}, {r['kernel']}: {r['step_ms']:.3f} ms, "
                         f"{r['step_over_batched_floor']:.2f}x its FFT floor ({r['fft_per_step']} "
                         f"transforms batched, {r['fft_floor_batched_ms']:.3f} ms; as the step calls "
                         f"them {r['fft_floor_ms']:.3f} ms, {r['step_over_floor']:.2f}x; target "
                         f"{TARGET_FLOOR_RATIO:g}x): "
                         + ("met" if ok else "NOT met"))
    paper = s.loc["paper", "wall_s_per_sim_s"]
    paper_175 = paper * MODEL_TIME_S
    for case in [c for c in s.index if c.startswith("standard-steady")]:
        r = s.loc[case]
        err = r.speed_um_per_s / REFERENCE_SPEED_UM_PER_S - 1.0
        ratio = paper_175 / r.wall_s
        ok = bool(r.steady) and abs(err) <= TARGET_SPEED_ERROR and ratio >= TARGET_SPEEDUP
        lines.append(f"steady state, {case}: {'steady' if r.steady else 'NOT steady'} after "
                     f"{r.sim_time_s:.0f} s of model time in {r.wall_s:.1f} s wall "
                     f"({r.peak_rss_mb:.0f} MB peak), v = {r.speed_um_per_s:.4f} um/s, "
                     f"{100 * err:+.2f}% against {REFERENCE_SPEED_UM_PER_S} (target 1%); "
                     f"paper needs {paper_175:.0f} s wall for {MODEL_TIME_S:g} s of model time "
                     f"({paper:.3g} s per simulated s, {s.loc['paper', 'peak_rss_mb']:.0f} MB): "
                     f"{ratio:.0f}x less (target {TARGET_SPEEDUP:g}x): " + ("met" if ok else "NOT met"))
    if "standard-steady" in s.index:
        base = s.loc["standard-steady"]
        for case in [c for c in s.index if c.startswith("standard-steady-")]:
            r = s.loc[case]
            dv = r.speed_um_per_s / base.speed_um_per_s - 1.0
            dh = r.effective_height_um / base.effective_height_um - 1.0
            ok = bool(r.steady) and abs(dv) <= 1e-3 and abs(dh) <= 1e-3
            lines.append(f"option {case} against the run from the cap: speed {100 * dv:+.3f}%, H_eff "
                         f"{100 * dh:+.3f}% (target 0.1% each), {base.wall_s / r.wall_s:.2f}x less wall: "
                         + ("equal accuracy" if ok else "NOT equal accuracy"))
    if STOKES_CONVERGED_CASE in s.index and "standard-steady" in s.index:
        c, d = s.loc[STOKES_CONVERGED_CASE], s.loc["standard-steady"]
        head = (f"standard-steady's error, split (against the same run with stokes_tol 1e-4: "
                f"v = {c.speed_um_per_s:.6f} um/s, {c.stokes_iterations_per_step:.1f} sweeps per step, "
                f"{c.wall_s / d.wall_s:.1f}x the wall)")
        if not (bool(c.steady) and bool(d.steady)):
            lines.append(head + ": no split, " + ("the converged run" if not c.steady else "standard-steady")
                         + " is NOT steady")
        else:
            rule = d.speed_um_per_s / c.speed_um_per_s - 1.0
            grid = c.speed_um_per_s / REFERENCE_CONVERGED_UM_PER_S - 1.0
            ref = REFERENCE_CONVERGED_UM_PER_S / REFERENCE_SPEED_UM_PER_S - 1.0
            lines.append(head + f": the Stokes stopping rule {100 * rule:+.2f}%, the grid {100 * grid:+.2f}% "
                         f"(against accurate converged, {REFERENCE_CONVERGED_UM_PER_S}), the reference's own "
                         f"rule {100 * ref:+.2f}% ({REFERENCE_SPEED_UM_PER_S} against it): "
                         + ("within" if abs(grid) <= TARGET_SPEED_ERROR else "NOT within")
                         + f" the target's {100 * TARGET_SPEED_ERROR:g}% with both solves converged")
    if "standard-window" in s.index:
        w, wp = s.loc["standard-window"], s.loc["standard-plain-window"]
        wf = s.loc["standard-fused-window"] if "standard-fused-window" in s.index else None
        fused = "" if wf is None else f", fused {wf.wall_s_per_sim_s:.4f}"
        kp = s.loc["paper", "kernel"] if "kernel" in s.columns else "default"
        kw = w.kernel if "kernel" in s.columns else "default"
        lines.append(f"wall per simulated second, standard: {kw} {w.wall_s_per_sim_s:.4f}{fused}, plain "
                     f"{wp.wall_s_per_sim_s:.4f} s/s; paper {kp} {paper:.3g}, plain "
                     f"{s.loc['paper-plain', 'wall_s_per_sim_s']:.3g} s/s: "
                     f"{paper / w.wall_s_per_sim_s:.0f}x per simulated second ({kw} against {kp})")
    return lines


def run_speed_bench(out: str | Path, *, quick: bool = False, force: bool = False, stream=None,
                    sweep_specs: list | None = None) -> dict:
    """``cellwet bench --suite speed``: the profile, the runs of :func:`speed_cases` (each in a
    fresh process, one at a time), the sweep of ``sweep_specs`` (Fig. 2's runs, from the CLI;
    none: no sweep target) and the verdict lines."""
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    t0 = time.perf_counter()
    profile = []
    for scene in ("single", "chamber"):
        for kernel in profiled_kernels():
            profile.append(_fresh(_profile_job, (scene, kernel, quick), fresh=not quick))
    print(f"profile: {time.perf_counter() - t0:.0f} s", file=stream, flush=True)
    rows = []
    for i, case in enumerate(cases := speed_cases(quick=quick)):
        rows.append(_fresh(steady_job, case, fresh=not quick))
        r = rows[-1]
        print(f"[{i + 1}/{len(cases)}] {case[0]}: {r['wall_s']:.1f} s wall for {r['sim_time_s']:.3g} s, "
              f"v = {r['speed_um_per_s']:.5g} um/s", file=stream, flush=True)
    sweep = None
    if sweep_specs:
        sweep = timed_sweep(sweep_specs, quick=quick)
        print(f"Fig. 2 sweep: {sweep['wall_s']:.0f} s wall", file=stream, flush=True)
    df = pd.DataFrame(rows)
    write_csv(outp / "speed.csv", df)
    lines = verdicts(df, profile, sweep)
    table = df.to_string(index=False, float_format=lambda v: f"{v:.4g}")
    text = (f"# cellwet bench --suite speed{' --quick' if quick else ''}\n\n"
            f"{time.perf_counter() - t0:.0f} s wall in all.\n\n" + profile_table(profile)
            + f"\n\n```\n{table}\n```\n\n" + "\n".join(f"- {ln}" for ln in lines) + "\n")
    atomic_write_text(outp / "speed.md", text)
    write_json(outp / "run.json", provenance(command="bench --suite speed", quick=quick,
                                             cases=[list(map(str, c)) for c in cases], fig2_sweep=sweep))
    return {"table": table, "targets": lines, "frame": df, "profile": profile, "sweep": sweep}


def map_verdict(sweep: dict) -> str:
    """The Fig. 4a map target: its runs (each to its steady state or the scene's 300 s) within
    :data:`TARGET_MAP_SWEEP_S` of wall time."""
    ok = sweep["wall_s"] <= TARGET_MAP_SWEEP_S
    return (f"sweep, Fig. 4a map ({sweep['runs']} {sweep['preset']} runs on {sweep['jobs']} processes): "
            f"{sweep['wall_s']:.0f} s wall ({sweep['wall_s'] / 60:.1f} min), {sweep['steady']} of "
            f"{sweep['runs']} steady by their time limit, the longest {sweep['max_sim_time_s']:.0f} s of "
            f"model time (target {TARGET_MAP_SWEEP_S:g} s): " + ("met" if ok else "NOT met"))


def run_map_bench(out: str | Path, specs: list, *, quick: bool = False, force: bool = False,
                  jobs: int = 2, stream=None) -> dict:
    """``cellwet bench --suite map``: Fig. 4a's map (``specs``, 8 x 8 from the CLI; 3 x 3 runs of
    1 s with ``--quick``) on ``jobs`` processes with a fresh cache, and its verdict."""
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    print(f"map: {len(specs)} runs on {jobs} processes ...", file=stream, flush=True)
    sweep = timed_sweep(specs, quick=quick, jobs=jobs, progress=True)
    line = map_verdict(sweep)
    atomic_write_text(outp / "map.md", f"# cellwet bench --suite map{' --quick' if quick else ''}\n\n- {line}\n")
    write_json(outp / "run.json", provenance(command="bench --suite map", quick=quick, sweep=sweep))
    return {"table": "", "targets": [line], "sweep": sweep}


def matrix_verdict(wall_s: float, *, readings: dict[str, int], claims: int, runs: int, jobs: int,
                   quick: bool) -> str:
    """The readings-matrix target: every figure under :data:`MATRIX_READINGS` within
    :data:`TARGET_MATRIX_S` of wall time (``quick``: a check that it runs, no verdict)."""
    held = ", ".join(f"{name} {n} of {claims}" for name, n in readings.items())
    head = (f"readings matrix ({len(readings)} readings, {runs} distinct runs, {jobs} processes, fresh cache): "
            f"{wall_s:.0f} s wall ({wall_s / 60:.1f} min); claims that hold: {held}")
    if quick:
        return head + " (--quick: measures nothing)"
    return head + f" (target {TARGET_MATRIX_S:g} s): " + ("met" if wall_s <= TARGET_MATRIX_S else "NOT met")


def run_matrix_bench(out: str | Path, run_matrix, *, quick: bool = False, force: bool = False, jobs: int = 2,
                     stream=None) -> dict:
    """``cellwet bench --suite matrix``: ``run_matrix(out_dir, jobs)`` (the CLI's closure over
    ``cellwet.paper.readings.reproduce_matrix`` with :data:`MATRIX_READINGS`, since the benchmarks
    sit beside the paper, not above it; it returns the matrix's wide DataFrame and the number of
    distinct runs) timed into ``out/matrix/``, and its verdict in ``out/matrix.md``."""
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    print(f"matrix: {len(MATRIX_READINGS)} readings on {jobs} processes ...", file=stream, flush=True)
    t0 = time.perf_counter()
    wide, runs = run_matrix(outp / "matrix", jobs)
    wall = time.perf_counter() - t0
    held = {r: int((wide[r] == "holds").sum()) for r in wide.columns if r not in ("figure", "id", "claim")}
    line = matrix_verdict(wall, readings=held, claims=len(wide), runs=runs, jobs=jobs, quick=quick)
    atomic_write_text(outp / "matrix.md",
                      f"# cellwet bench --suite matrix{' --quick' if quick else ''}\n\n- {line}\n")
    write_json(outp / "run.json", provenance(command="bench --suite matrix", quick=quick, jobs=jobs, wall_s=wall,
                                             runs=runs, claims_held=held))
    return {"table": "", "targets": [line], "wall_s": wall}
