"""Speed for accuracy: ``cellwet bench --suite sim``.

Every case integrates the same scene from the same initial condition over the same simulated
window ``[0, T]`` and is compared with a reference run over that window:

* error: relative difference of the mean centre-of-mass speed over ``[T/2, T]``, of ``H_eff`` and of
  the bottom contact length at ``T``;
* cost: wall time per simulated second (each case in its own fresh process, one at a time, so
  the timings do not compete), steps, mean Stokes iterations per step, peak resident memory.

Why a window and not the steady state: a steady state takes 100-300 s of simulated time, which
costs the ``paper`` preset about an hour per run on this machine. The time to reach steady state
is physical (the same for every case to within the stopping rule), so the ratio of wall time per
simulated second is the ratio of time to steady state. The error over the window measures the
discretisation of the dynamics; the error of the steady values themselves comes from the
convergence study (``cellwet validate --study convergence``).

The reference is the ``paper`` grid spacing (dx = 50/256 um) in a box sized to the scene, with the
paper's dt and a Stokes tolerance ten times tighter than ``standard``; its own uncertainty is
estimated by successive refinement: the ``reference-coarse`` case (dx = 50/192 um) is run too and
the reference is trusted to about the difference between them.
"""

from __future__ import annotations

import math
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.bench.variants import load_variants
from cellwet.outputs import atomic_write_text, prepare_out_dir, provenance, releases_out_dirs, write_csv, write_json
from cellwet.parallel import process_pool, result
from cellwet.report.bench_plots import plot_pareto, plot_placement, plot_steady_pareto
from cellwet.sim.grid import NumpyFFT, ScipyFFT
from cellwet.sim.params import PRESETS, preset
from cellwet.sim.results import run_scene
from cellwet.sim.run import window_speed
from cellwet.sim.scene import build_scene

VARIANTS = load_variants()  # cellwet/bench/variants.toml
SCENES = VARIANTS.scenes
# steady-state variants beyond the presets: label -> (preset, numerics overrides)
PLACEMENT_VARIANTS: dict[str, tuple[str, dict]] = VARIANTS.placement
# `cellwet bench --suite rows`: each at the default placement, to its steady state, against the
# last (the finest)
ROWS_STUDY = VARIANTS.rows_study


@dataclass(frozen=True)
class BenchCase:
    """One benchmark run: a scene, a preset and numerics overrides; ``fft`` picks the backend."""

    label: str
    scene: str
    preset: str
    sets: dict = field(default_factory=dict)
    fft: str = "scipy"
    group: str = "variant"


def _grid_sets(scene: str, nx: int, dt_s: float) -> dict:
    """nx over 50 um with square cells; ny follows the scene's box (25 um, or h + 6 um)."""
    dx = 50.0 / nx
    ly = 25.0 if scene == "single" else SCENES["chamber"][1]["chamber_height_um"] + 6.0
    ny = 2 * int(math.ceil(ly / dx / 2))
    return {"nx": nx, "ny": ny, "domain_y_um": ny * dx, "dt_s": dt_s}


def scene_numerics(scene: str, preset: str, sets: dict | None = None):
    """The numerics a bench scene gets under ``preset`` (its grid spacing, its substrate)."""
    name, base = SCENES[scene]
    return build_scene(name, preset_name=preset, sets={**base, **(sets or {})}).numerics


def placement_variant(label: str) -> tuple[str, str, dict]:
    """(label, preset, overrides) of a preset name or a :data:`PLACEMENT_VARIANTS` label."""
    if label in PLACEMENT_VARIANTS:
        p, sets = PLACEMENT_VARIANTS[label]
        return label, p, dict(sets)
    return label, label, {}


def _paper_sets(scene: str) -> dict:
    """The paper's box for a scene (``paper_box`` in ``variants.toml``: a chamber keeps the
    paper's spacing in a 50 um box)."""
    return dict(VARIANTS.paper_boxes[scene])


def bench_cases(*, quick: bool) -> list[BenchCase]:
    """The window cases of ``variants.toml``, scene by scene (only the single scene, and no
    ``full`` case, with ``quick``), each with its overrides worked out."""
    cases = []
    for sc in (("single",) if quick else tuple(SCENES)):
        for w in VARIANTS.window:
            if sc not in w.scenes or (quick and w.full):
                continue
            pre, sets = w.preset, {}
            if w.variant is not None:
                pre, vsets = PLACEMENT_VARIANTS[w.variant]
                sets.update(vsets)
            if w.grid is not None:
                sets.update(_grid_sets(sc, w.grid["nx"], float(w.grid["dt_s"])))
            if w.paper_box:
                sets.update(_paper_sets(sc))
            sets.update(w.sets)
            if w.face_shift_rows:
                n = scene_numerics(sc, pre)
                sets["substrate_thickness_um"] = n.substrate_thickness_um + w.face_shift_rows * n.dy_um
            cases.append(BenchCase(w.label, sc, pre, sets, fft=w.fft, group=w.group))
    return cases


def speed_window_start(t_end: float, sweep_period_s: float) -> float:
    """Where the window benchmark's speed average starts: the second half of the window, or with
    a face sweep the last whole sweep periods that fit in it (at least one): a part of a sweep
    would weigh some placements more than others."""
    if not sweep_period_s:
        return 0.5 * t_end
    k = max(1, int(0.5 * t_end / sweep_period_s + 1e-9))
    return max(0.0, t_end - k * sweep_period_s)


def _run_case(job: tuple[BenchCase, float, float]) -> dict:
    """Run one case in this (fresh) process and measure it: (case, window end, start of the speed
    average)."""
    case, t_end, t_start = job
    name, base = SCENES[case.scene]
    # no steady-state stop: every case covers the same window
    sets = {**base, **case.sets, "max_time_s": t_end, "steady_window_s": 10 * t_end}
    row = {"scene": case.scene, "case": case.label, "group": case.group, "preset": case.preset,
           "fft": case.fft}
    try:
        sc = build_scene(name, preset_name=case.preset, sets=sets)
        n = sc.numerics
        row.update(nx=n.nx, ny=n.ny, domain_x_um=n.domain_x_um, domain_y_um=n.domain_y_um,
                   dt_s=n.dt_s, stokes_method=n.stokes_method, stokes_tol=n.stokes_tol,
                   stokes_max_iter=n.stokes_max_iter, dtype=n.dtype,
                   eps_over_dx=sc.params.interface_width_um / n.dx_um)
        _, state, rec, _ = run_scene(sc, fft=NumpyFFT() if case.fft == "numpy" else ScipyFFT())
        last = rec.samples[-1]
        row.update(
            wall_s=rec.wall_s, sim_time_s=state.t_s, steps=state.step,
            wall_s_per_sim_s=rec.wall_s / state.t_s,
            speed_um_per_s=window_speed(rec.samples, t_start, t_end),
            effective_height_um=last.effective_height_um,
            contact_length_bottom_um=float(last.contact_length_bottom_um),
            stokes_iterations_per_step=float(np.mean([s.stokes_iterations for s in rec.samples])),
            stokes_residual=float(np.mean([s.stokes_residual for s in rec.samples[1:]] or [np.nan])),
            max_area_drift=rec.max_area_drift, error="")
    except CellwetError as exc:  # a refused setting or a stopped run is a result of the bench too
        row["error"] = str(exc)
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


QUANTITIES = ("speed_um_per_s", "effective_height_um", "contact_length_bottom_um")


def add_errors(df: pd.DataFrame) -> pd.DataFrame:
    """Relative errors against each scene's ``reference`` and wall-time ratios against ``paper``.

    ``error_max`` is the largest of the speed and H_eff errors (the issue's 1% / 5% targets);
    ``speedup_vs_paper`` = paper's wall time per simulated second / the case's.
    """
    out = []
    for scene, d in df.groupby("scene", sort=False):
        d = d.copy()
        ref = d[d.case == "reference"]
        pap = d[d.case == "paper"]
        for q in QUANTITIES:
            r = float(ref[q].iloc[0]) if len(ref) and q in ref else np.nan
            d[f"{q}_rel_error"] = (d[q] - r).abs() / abs(r) if q in d else np.nan
        d["error_max"] = d[["speed_um_per_s_rel_error", "effective_height_um_rel_error"]].max(axis=1, skipna=False)
        p = float(pap["wall_s_per_sim_s"].iloc[0]) if len(pap) and "wall_s_per_sim_s" in pap else np.nan
        d["speedup_vs_paper"] = p / d["wall_s_per_sim_s"] if "wall_s_per_sim_s" in d else np.nan
        out.append(d)
    return pd.concat(out, ignore_index=True)


TARGETS = {"accurate": (0.01, 50.0), "standard": (0.01, 50.0), "draft": (0.05, 200.0)}


def target_lines(df: pd.DataFrame) -> list[str]:
    """The issue's targets, met or not, per scene."""
    lines = []
    for _, r in df[df.case.isin(list(TARGETS))].iterrows():
        tol, ratio = TARGETS[r.case]
        ok = bool(r.error_max <= tol and r.speedup_vs_paper >= ratio)
        lines.append(f"{r.scene} {r.case}: window error {100 * r.error_max:.2f}% (target {100 * tol:g}% "
                     "in the steady state: --suite rows), "
                     f"{r.speedup_vs_paper:.1f}x faster than paper (target {ratio:g}x): "
                     f"{'met' if ok else 'NOT met'}")
    return lines


TABLE_COLUMNS = ["scene", "case", "nx", "ny", "dt_s", "stokes_tol", "dtype", "wall_s_per_sim_s",
                 "speedup_vs_paper", "steps", "stokes_iterations_per_step", "peak_rss_mb",
                 "speed_um_per_s", "speed_um_per_s_rel_error", "effective_height_um_rel_error",
                 "contact_length_bottom_um_rel_error", "error"]


@releases_out_dirs
def run_sim_bench(out: str | Path, *, quick: bool = False, window_s: float | None = None,
                  force: bool = False, stream=None) -> dict:
    """Run every case (one fresh process each, one at a time), then tabulate and plot."""
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    t_end = float(window_s or (10.0 if quick else 30.0))
    # the speed is averaged over whole sweeps of the reference's (standard's) face sweep
    t_start = speed_window_start(t_end, preset("standard").face_sweep_period_steps_s)
    cases = bench_cases(quick=quick)
    rows = []
    t0 = time.perf_counter()
    for i, case in enumerate(cases):
        with ProcessPoolExecutor(max_workers=1) as ex:  # fresh process: clean timing and peak RSS
            row = ex.submit(_run_case, (case, t_end, t_start)).result()
        rows.append(row)
        msg = row["error"] or (f"{row['wall_s_per_sim_s']:.3g} s/s, v = {row['speed_um_per_s']:.5g} um/s")
        print(f"[{i + 1}/{len(cases)}] {case.scene} {case.label}: {msg}", file=stream, flush=True)
        write_csv(outp / "bench_sim_partial.csv", pd.DataFrame(rows))
    (outp / "bench_sim_partial.csv").unlink()
    df = add_errors(pd.DataFrame(rows))
    write_csv(outp / "bench_sim.csv", df)
    plot_pareto(df, outp / "bench_sim_pareto.png")
    cols = [c for c in TABLE_COLUMNS if c in df]
    table = df[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}")
    lines = target_lines(df)
    ref_unc = []
    for scene, d in df.groupby("scene", sort=False):
        c = d[d.case == "reference-coarse"]
        if len(c) and not c.error.iloc[0]:
            ref_unc.append(f"{scene}: reference-coarse differs from the reference by "
                           f"{100 * c.error_max.iloc[0]:.2f}% (successive refinement: the reference's "
                           "own error is of this order or below if the convergence is monotone)")
    text = (f"# cellwet bench --suite sim\n\nwindow: 0-{t_end:g} s simulated (speed averaged over "
            f"{t_start:g}-{t_end:g} s); errors against the reference over that window; "
            f"{time.perf_counter() - t0:.0f} s wall in all.\n\n```\n{table}\n```\n\n"
            + "\n".join(f"- {s}" for s in lines + ref_unc) + "\n")
    atomic_write_text(outp / "bench_sim.md", text)
    write_json(outp / "run.json", provenance(command="bench --suite sim", quick=quick, window_s=t_end,
                                             speed_window_start_s=t_start,
                                             cases=[{"label": c.label, "scene": c.scene, "preset": c.preset,
                                                     "sets": c.sets, "fft": c.fft} for c in cases]))
    return {"table": table, "targets": lines + ref_unc, "frame": df}


# the issue's three figure points (scene, overrides shared by both, key, from, to): Fig. 2's
# A = 20 -> 30 pN (to its trend runs' time limit), Fig. 3's h = 6 -> 8 um, Fig. 3d's bottom 30 -> 40 pN
CONTINUATION_CASES = (
    ("single_substrate", (("max_time_s", 1200.0),), "adhesion_pN", 20.0, 30.0),
    ("chamber", (), "chamber_height_um", 6.0, 8.0),
    ("chamber", (("chamber_height_um", 6.0),), "adhesion_pN", 30.0, 40.0),
)


def continuation_verdict(cold: dict, warm: dict, *, steady_tol: float) -> tuple[bool, str]:
    """Whether a continued run gave the cold run's answer: both steady with the same kind
    (fixed or periodic) and speeds within ``steady_tol |v_cold|`` (the preset's steady rule's
    relative tolerance on speed); with a one-line reason."""
    vc, vw = cold.get("speed_um_per_s"), warm.get("speed_um_per_s")
    if cold.get("error") or warm.get("error") or vc is None or vw is None:
        return False, f"a run failed ({cold.get('error') or warm.get('error') or 'no speed'})"
    kinds = (cold.get("steady_kind"), warm.get("steady_kind"))
    dv = abs(vw - vc)
    ok = bool(cold.get("steady") and warm.get("steady") and kinds[0] == kinds[1]
              and dv <= steady_tol * abs(vc))
    return ok, (f"speed {vw:.6g} against cold {vc:.6g} um/s ({100 * (vw - vc) / abs(vc):+.3f}%, tol "
                f"{100 * steady_tol:g}%), steady {kinds[1]} against {kinds[0]}")


@releases_out_dirs
def run_continuation_study(out: str | Path, *, preset: str = "standard", force: bool = False,
                           cases=CONTINUATION_CASES) -> dict:
    """Continuation: does starting a sweep point from its neighbour's steady state give the cold
    run's answer, and in less time? For each case ``(scene, shared overrides, key, from, to)``:
    ``to`` from the initial shape, and from ``from``'s final state carried onto ``to``'s grid and
    box (:func:`cellwet.sim.continuation.start_state`); the steady values, the model and wall time
    each took, and :func:`continuation_verdict`."""
    from cellwet.sim.continuation import start_state

    outp = prepare_out_dir(out, force=force)
    finals: dict = {}
    rows, lines = [], []

    def one(scene, sets, start=None):
        sc = build_scene(scene, preset_name=preset, sets=dict(sets))
        _, state, rec, s = run_scene(sc, start)
        return sc, state, s

    for scene, shared, key, v_from, v_to in cases:
        got = {}
        for v in (v_from, v_to):
            sets = tuple(sorted(dict(shared, **{key: v}).items()))
            if (scene, sets) not in finals:
                finals[(scene, sets)] = one(scene, sets)
            got[v] = finals[(scene, sets)]
        src_sc, src_state, _ = got[v_from]
        dst_sc, _, cold = got[v_to]
        start = start_state(src_state.phi, src_scene=src_sc, dst_scene=dst_sc, sweep_step=src_state.sweep_step,
                            ux=src_state.ux, uy=src_state.uy)
        _, _, warm = one(scene, tuple(sorted(dict(shared, **{key: v_to}).items())), start)
        ok, why = continuation_verdict(cold, warm, steady_tol=dst_sc.numerics.steady_tol)
        lines.append(f"{scene} {key} {v_from:g} -> {v_to:g}: {'same answer' if ok else 'NOT the same'}: {why}; "
                     f"model time {warm['sim_time_s']:.1f} s against {cold['sim_time_s']:.1f} s cold, wall "
                     f"{warm['wall_s']:.1f} s against {cold['wall_s']:.1f} s")
        for how, s in (("cold", cold), (f"from {key} = {v_from:g}", warm)):
            rows.append({"scene": scene, "key": key, "value": v_to, "start": how,
                         "speed_um_per_s": s["speed_um_per_s"], "effective_height_um": s["effective_height_um"],
                         "steady": s["steady"], "steady_kind": s.get("steady_kind"),
                         "sim_time_to_steady_s": s["sim_time_s"], "wall_s": s["wall_s"], "same_answer": ok})
    df = pd.DataFrame(rows)
    write_csv(outp / "continuation.csv", df)
    table = df.to_string(index=False, float_format=lambda v: f"{v:.6g}")
    atomic_write_text(outp / "continuation.md", f"# Continuation ({preset})\n\n```\n{table}\n```\n\n"
                      + "\n".join(f"- {s}" for s in lines) + "\n")
    write_json(outp / "run.json", provenance(command="bench --suite continuation", preset=preset,
                                             cases=[list(c) for c in cases]))
    return {"table": table, "frame": df, "targets": lines}


def _run_placement(job: tuple[str, str, float, float]) -> dict:
    """One steady run of ``preset`` with the substrate face moved by ``offset_rows`` grid rows; a
    refused setting or a stopped run is recorded with its message (``error``), not raised."""
    scene, preset, offset_rows, max_time_s = job
    name, base = SCENES[scene]
    label, preset_name, sets = placement_variant(preset)
    n = scene_numerics(scene, preset_name, sets)
    # one substrate: the face moved by a thicker slab; a chamber: both faces translated together
    # (its box is sized from the slabs, so a thicker slab would move the faces by whole rows)
    if name == "chamber":
        move = {"face_offset_um": offset_rows * n.dy_um}
        face_y = 0.5 * (n.domain_y_um - float(base.get("chamber_height_um", 6.0))) + offset_rows * n.dy_um
    else:
        face_y = n.substrate_thickness_um + offset_rows * n.dy_um
        move = {"substrate_thickness_um": face_y}
    row = {"scene": scene, "preset": label, "offset_rows": offset_rows, "face_y_um": face_y,
           "speed_um_per_s": np.nan, "effective_height_um": np.nan,
           "contact_length_bottom_um": np.nan, "steady": False, "sim_time_s": np.nan,
           "wall_s": np.nan, "error": ""}
    try:
        sc = build_scene(name, preset_name=preset_name,
                         sets={**base, **sets, **move, "max_time_s": max_time_s})
        _, state, rec, s = run_scene(sc)
    except CellwetError as exc:
        row["error"] = str(exc)
        return row
    row.update(speed_um_per_s=s["speed_um_per_s"], effective_height_um=s["effective_height_um"],
               contact_length_bottom_um=s["contact_length_bottom_um"], steady=s["steady"],
               sim_time_s=state.t_s, wall_s=rec.wall_s)
    return row


@releases_out_dirs
def run_placement_study(out: str | Path, *, scene: str = "single",
                        presets: tuple[str, ...] = ("draft", "standard", "accurate"),
                        offsets: int = 4, max_time_s: float = 300.0, jobs: int = 2,
                        force: bool = False, stream=None, title: str = "placement",
                        paper_window_s: float = 0.0) -> dict:
    """Where the substrate face falls between grid rows: each preset run to its steady state with
    the face moved by ``k / offsets`` of a row (k = 0 .. offsets - 1).

    The continuum problem is the same for every offset (it is translation invariant in y), so the
    spread of the steady values over the offsets is a discretisation error that a window
    benchmark at one placement does not see. Per preset: mean, spread (max - min) / mean, the
    default placement's (k = 0) and the offset-mean's difference from the finest preset's
    offset-mean (the last of ``presets``). A preset may also be a :data:`PLACEMENT_VARIANTS`
    label. With ``offsets = 1`` it is a steady-state resolution study at the default placement
    (``cellwet bench --suite rows``, ``title="rows"``).

    With ``paper_window_s`` the ``paper`` preset is timed over that window in the same pool, and
    each preset's steady runs are given as a multiple of its cost per simulated second
    (``x_paper``: paper's wall time per simulated second over the case's, the case's over its
    whole steady run; the paper's iteration does about one sweep per step from the first step
    on, so its rate over a short window is its rate over a steady run), with the issue's
    targets (:data:`TARGETS`) judged on the steady error against the finest preset.
    """
    if not (isinstance(jobs, int) and jobs >= 1):
        raise CellwetError(f"--jobs: expected an integer >= 1, got {jobs!r}")
    if not presets:
        raise CellwetError("--presets: expected at least one preset or variant")
    for p in presets:
        if p not in PRESETS and p not in PLACEMENT_VARIANTS:
            raise CellwetError(f"--presets: {p!r} is neither a preset nor a variant; expected one of "
                               f"{', '.join(sorted(PRESETS) + sorted(PLACEMENT_VARIANTS))}")
    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    jobs_list = [(scene, p, k / offsets, max_time_s) for p in presets for k in range(offsets)]
    t0 = time.perf_counter()
    rows = []

    def cost(job):  # grid points per simulated second: the costliest runs are started first
        _, p, sets = placement_variant(job[1])
        n = scene_numerics(scene, p, sets)
        return n.nx * n.ny / n.dt_s

    with process_pool(jobs) as ex:
        futures = {}
        paper = None
        if paper_window_s > 0:
            paper = ex.submit(_run_case, (BenchCase("paper", scene, "paper", _paper_sets(scene)),
                                          paper_window_s, 0.5 * paper_window_s))
        for j in sorted(range(len(jobs_list)), key=lambda j: -cost(jobs_list[j])):
            futures[j] = ex.submit(_run_placement, jobs_list[j])
        for i in range(len(jobs_list)):
            row = result(futures[i])
            rows.append(row)
            what = (f"stopped: {row['error']}" if row["error"] else
                    f"v = {row['speed_um_per_s']:.5g} um/s, H_eff = {row['effective_height_um']:.4g} um, "
                    f"steady {row['steady']} at {row['sim_time_s']:.0f} s")
            print(f"[{i + 1}/{len(jobs_list)}] {row['preset']} face +{row['offset_rows']:.2f} row: {what}",
                  file=stream, flush=True)
        paper_rate = np.nan
        if paper is not None:
            prow = result(paper)
            paper_rate = prow.get("wall_s_per_sim_s", np.nan) if not prow["error"] else np.nan
            print(f"paper timed over {paper_window_s:g} s: "
                  f"{prow['error'] or format(paper_rate, '.3g') + ' s per simulated s'}",
                  file=stream, flush=True)
    df = pd.DataFrame(rows)
    ref = df[df.preset == presets[-1]]
    summary = []
    for p, d in df.groupby("preset", sort=False):
        rate = (d.wall_s / d.sim_time_s).mean()
        r = {"preset": p, "n_offsets": len(d), "all_steady": bool(d.steady.all()),
             "mean_wall_s": d.wall_s.mean(), "wall_s_per_sim_s": rate, "x_paper": paper_rate / rate}
        for q in ("speed_um_per_s", "effective_height_um"):
            m = d[q].mean()
            r[f"{q}_mean"] = m
            r[f"{q}_spread"] = (d[q].max() - d[q].min()) / m
            r[f"{q}_default_vs_finest_mean"] = d[d.offset_rows == 0][q].iloc[0] / ref[q].mean() - 1
            r[f"{q}_mean_vs_finest_mean"] = m / ref[q].mean() - 1
        summary.append(r)
    sm = pd.DataFrame(summary)
    write_csv(outp / f"{title}.csv", df)
    write_csv(outp / f"{title}_summary.csv", sm)
    if offsets > 1:
        plot_placement(df, outp / f"{title}.png")
    else:
        plot_steady_pareto(sm, outp / f"{title}.png")
    fmt = lambda v: f"{v:.4g}"  # noqa: E731
    verdicts = steady_target_lines(sm, presets[-1]) if paper is not None else []
    text = (f"# cellwet bench --suite {title} ({scene})\n\nEach preset to its steady state "
            f"(at most {max_time_s:g} s) with the substrate face moved by k/{offsets} of a grid row; "
            f"{time.perf_counter() - t0:.0f} s wall.\n\n```\n{df.to_string(index=False, float_format=fmt)}\n```\n\n"
            f"```\n{sm.to_string(index=False, float_format=fmt)}\n```\n"
            + "".join(f"\n- {v}" for v in verdicts) + ("\n" if verdicts else ""))
    atomic_write_text(outp / f"{title}.md", text)
    variants = {p: {"preset": PLACEMENT_VARIANTS[p][0], "numerics": PLACEMENT_VARIANTS[p][1]}
                for p in presets if p in PLACEMENT_VARIANTS}
    write_json(outp / "run.json", provenance(command=f"bench --suite {title}", scene=scene,
                                             presets=list(presets), variants=variants,
                                             offsets=offsets, max_time_s=max_time_s,
                                             paper_window_s=paper_window_s, paper_s_per_sim_s=paper_rate))
    return {"frame": df, "summary": sm, "text": text, "targets": verdicts}


def steady_target_lines(sm: pd.DataFrame, finest: str) -> list[str]:
    """The issue's targets on the steady state: the larger of the speed's and H_eff's error of the
    offset-mean against the finest preset's, and the cost against paper's (``x_paper``)."""
    lines = []
    for _, r in sm[sm.preset.isin(list(TARGETS))].iterrows():
        tol, ratio = TARGETS[r.preset]
        err = max(abs(r.speed_um_per_s_mean_vs_finest_mean), abs(r.effective_height_um_mean_vs_finest_mean))
        spread = max(r.speed_um_per_s_spread, r.effective_height_um_spread)
        ok = bool(r.all_steady and err <= tol and r.x_paper >= ratio)
        where = f" (spread over {r.n_offsets} placements {100 * spread:.2f}%)" if r.n_offsets > 1 else ""
        lines.append(f"{r.preset}: steady error {100 * err:.2f}% against {finest}{where} (target "
                     f"{100 * tol:g}%), {r.x_paper:.1f}x less wall time per simulated second than paper "
                     f"(target {ratio:g}x): {'met' if ok else 'NOT met'}")
    return lines
