"""The Stokes stopping rule on the swept orbit: ``cellwet bench --suite stokes``.

With the faces fixed, a steady state of the co-moving step is a fixed point, ``u_{k+1} = u_k``,
so the Stokes iteration is exact there whatever its stopping rule. With the face sweep
(``face_sweep_period_s``) the geometry moves by ``dy/N`` every step and the state is a periodic
orbit, not a fixed point: the warm-started iteration, stopped by
``max|u_{k+1} - u_k| / max|u_k| < stokes_tol`` (about one sweep per step at ``standard``'s
1e-2), then lags the exact solution in its slowest modes, and the steady speed carries that lag.

Per figure point (Fig. 2's one substrate at A = 10 / 20 / 40 pN, Fig. 3's 30/30 pN chamber at
h = 4 / 6 / 10 um) the suite runs ``standard`` as it is and with the iteration converged
(``stokes_tol`` = :data:`CONVERGED_TOL`, at most :data:`CONVERGED_MAX_ITER` sweeps per step),
each from the initial shape to the steady-state rule, and a second route to the lag-free value
at A = 20 pN: the faces fixed at :data:`PLACEMENTS` placements between rows, each a fixed point,
their mean (what the sweep averages within one run). The verdict per point: the default's speed
against the converged one, within the steady rule's tolerance (``steady_tol``) or not.
"""

from __future__ import annotations

import sys

import pandas as pd

from cellwet.outputs import atomic_write_text, markdown_table, prepare_out_dir, provenance, write_csv, write_json
from cellwet.parallel import process_pool, result

CONVERGED_TOL = 1e-4
CONVERGED_MAX_ITER = 200
PLACEMENTS = 4
# (point label, bench scene, overrides): the figures' ends and middles
POINTS = (("Fig. 2, A = 10 pN", "single", {"adhesion_pN": 10.0}),
          ("Fig. 2, A = 20 pN", "single", {"adhesion_pN": 20.0}),
          ("Fig. 2, A = 40 pN", "single", {"adhesion_pN": 40.0}),
          ("Fig. 3, h = 4 um", "chamber", {"chamber_height_um": 4.0}),
          ("Fig. 3, h = 6 um", "chamber", {"chamber_height_um": 6.0}),
          ("Fig. 3, h = 10 um", "chamber", {"chamber_height_um": 10.0}))
COLUMNS = ("point", "case", "scene", "speed_um_per_s", "effective_height_um", "sim_time_s", "wall_s",
           "stokes_iterations_per_step", "steady")
TABLE = {"point": "{point}", "case": "{case}", "speed um/s": "{speed_um_per_s:.6f}",
         "H_eff um": "{effective_height_um:.4f}", "model s": "{sim_time_s:.1f}", "wall s": "{wall_s:.1f}",
         "Stokes sweeps per step": "{stokes_iterations_per_step:.2f}", "steady": "{steady}"}


def stokes_cases(*, quick: bool) -> list[tuple]:
    """The jobs of the suite: (point, case, scene, sets) for :func:`_job`."""
    short = {"max_time_s": 1.0} if quick else {}
    converged = {"stokes_tol": CONVERGED_TOL, "stokes_max_iter": CONVERGED_MAX_ITER}
    jobs = []
    for point, scene, sets in POINTS:
        jobs.append((point, "default", scene, {**sets, **short}))
        jobs.append((point, "converged", scene, {**sets, **converged, **short}))
    return jobs


def placement_cases(dy_um: float, *, quick: bool) -> list[tuple]:
    """A = 20 pN with the faces fixed at ``k dy / PLACEMENTS``, k = 0 .. PLACEMENTS - 1."""
    short = {"max_time_s": 1.0} if quick else {}
    return [("Fig. 2, A = 20 pN", f"fixed at {k}/{PLACEMENTS} row", "single",
             {"adhesion_pN": 20.0, "face_sweep_period_s": 0.0, "face_offset_um": k * dy_um / PLACEMENTS,
              **short}) for k in range(PLACEMENTS)]


def _job(job: tuple) -> dict:
    from cellwet.bench.speed import steady_job

    point, case, scene, sets = job
    r = steady_job((case, scene, "standard", "auto", sets, None))
    return {"point": point, "case": case, "scene": scene, **{k: r[k] for k in COLUMNS[3:]}}


def lag_verdicts(df: pd.DataFrame, *, steady_tol: float) -> list[str]:
    """One line per point: the default against the converged iteration (speed, H_eff, wall), and
    at A = 20 pN the fixed placements' mean beside them."""
    lines = []
    for point, g in df.groupby("point", sort=False):
        c = g.set_index("case")
        if not {"default", "converged"} <= set(c.index):
            continue
        d, v = c.loc["default"], c.loc["converged"]
        dv = d.speed_um_per_s / v.speed_um_per_s - 1.0
        dh = d.effective_height_um / v.effective_height_um - 1.0
        ok = abs(dv) <= steady_tol
        line = (f"{point}: default {d.speed_um_per_s:.6f} um/s ({d.stokes_iterations_per_step:.2f} sweeps "
                f"per step), converged {v.speed_um_per_s:.6f} ({v.stokes_iterations_per_step:.1f} per step, "
                f"{v.wall_s / d.wall_s:.1f}x the wall): speed {100 * dv:+.2f}%, H_eff {100 * dh:+.2f}%")
        fixed = g[g.case.str.startswith("fixed")]
        if len(fixed):
            mean = fixed.speed_um_per_s.mean()
            line += (f"; the faces fixed at {len(fixed)} placements, mean {mean:.6f} um/s (default "
                     f"{100 * (d.speed_um_per_s / mean - 1):+.2f}%, converged "
                     f"{100 * (v.speed_um_per_s / mean - 1):+.2f}%, {int(fixed.steady.sum())} of "
                     f"{len(fixed)} steady)")
        lines.append(line + f": {'within' if ok else 'NOT within'} the steady tolerance "
                     f"({100 * steady_tol:g}%)")
    return lines


def run_stokes_bench(out, *, quick: bool = False, force: bool = False, jobs: int = 2, stream=None) -> dict:
    """``cellwet bench --suite stokes``: :func:`stokes_cases` and :func:`placement_cases` on
    ``jobs`` processes into ``out/stokes.csv`` and ``out/stokes.md`` (``--quick``: 1 s of model
    time each, a check that the suite runs)."""
    from cellwet.sim.scene import build_scene

    stream = stream or sys.stderr
    outp = prepare_out_dir(out, force=force)
    n = build_scene("single_substrate", preset_name="standard").numerics
    cases = stokes_cases(quick=quick) + placement_cases(n.domain_y_um / n.ny, quick=quick)
    # the longest first, so that two processes end together
    order = sorted(range(len(cases)), key=lambda i: cases[i][1] != "converged")
    rows: dict[int, dict] = {}
    with process_pool(jobs) as ex:
        futures = {i: ex.submit(_job, cases[i]) for i in order}
        for i in order:
            rows[i] = result(futures[i])
            r = rows[i]
            print(f"stokes {r['point']}, {r['case']}: {r['speed_um_per_s']:.6f} um/s, {r['wall_s']:.1f} s wall",
                  file=stream, flush=True)
    df = pd.DataFrame([rows[i] for i in range(len(cases))], columns=list(COLUMNS))
    lines = lag_verdicts(df, steady_tol=n.steady_tol)
    if quick:
        lines = [f"--quick (1 s of model time each, not a measurement): {x}" for x in lines]
    table = markdown_table(df, TABLE)
    write_csv(outp / "stokes.csv", df)
    atomic_write_text(outp / "stokes.md", f"# cellwet bench --suite stokes{' --quick' if quick else ''}\n\n"
                      + table + "\n\n" + "\n".join(f"- {x}" for x in lines) + "\n")
    write_json(outp / "run.json", provenance(command="bench --suite stokes", quick=quick, jobs=jobs,
                                             converged_tol=CONVERGED_TOL, converged_max_iter=CONVERGED_MAX_ITER,
                                             placements=PLACEMENTS, preset="standard",
                                             cases=[[p, c, sc, sets] for p, c, sc, sets in cases]))
    return {"table": table, "targets": lines, "rows": df}

