"""``cellwet branches``: the 30/30 pN chamber's steady states as branches in the chamber height, per
reading: the mirror-symmetric branch and, where it is unstable, the lopsided branch, each point
with its stability (docs/continuation.md, "Branches").

For each reading (a table of ``cellwet/paper/readings.toml`` or one given as KEY=VALUE sets):

1. the symmetric branch by pseudo-arclength continuation in h over ``h_range_um``
   (:func:`cellwet.sim.branches.follow_branch` on the mirror-projected maps), from Newton solves
   at the lowest height and a quarter micron above it (after a short time-stepped approach);
2. at every point the leading multipliers of the full map (:func:`cellwet.sim.branches.stability`):
   the leading growth rate, the leading odd (symmetry-breaking) rate, stable or not;
3. where the symmetric branch has an unstable odd mode: the symmetric state at the largest odd
   rate plus that mode, time-stepped until it is lopsided, solved by Newton without the projection
   and continued both ways in h until it meets the symmetric branch or leaves the range.

Outputs: ``branches.csv`` (one row per point), ``branches.md``, ``branches.png`` (speed, H_eff and
the contact ratio against h; solid stable, dashed unstable), ``modes.png`` (the leading unstable
mode of each symmetric branch), ``modes.npz``, ``run.json``.
"""

from __future__ import annotations

import logging
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import OutDir, markdown_table, provenance, write_csv, write_json, atomic_write_text

log = logging.getLogger(__name__)

COLUMNS = ["reading", "branch", "h_um", "speed_um_per_s", "effective_height_um", "contact_bottom_um",
           "contact_top_um", "contact_ratio_bottom_over_top", "odd_fraction", "growth_rate_per_s",
           "leading_mode_odd", "odd_growth_rate_per_s", "stable", "residual", "newton_iterations",
           "map_evaluations", "stability_map_evaluations", "wall_s"]


def _row(family, point, reading: str, branch: str, *, count: int, wall0: float):
    from cellwet.sim.branches import stability

    o = family.observe(point.x, point.lam)
    family.settle_velocity(point.x, point.lam)  # the map of this point (its own velocity start)
    st = stability(family, point.x, point.lam, count=count)
    odd = st.odd_fraction > 0.5
    odd_rates = st.growth_rate_per_s[odd]
    ratio = o["contact_bottom_um"] / o["contact_top_um"] if o["contact_top_um"] > 0 else math.inf
    row = {"reading": reading, "branch": branch, "h_um": point.lam, "speed_um_per_s": point.speed,
           "effective_height_um": o["effective_height_um"], "contact_bottom_um": o["contact_bottom_um"],
           "contact_top_um": o["contact_top_um"], "contact_ratio_bottom_over_top": ratio,
           "odd_fraction": o["odd_fraction"], "growth_rate_per_s": float(st.growth_rate_per_s[0]),
           "leading_mode_odd": bool(odd[0]),
           "odd_growth_rate_per_s": float(odd_rates[0]) if odd_rates.size else math.nan,
           "stable": st.stable, "residual": point.residual, "newton_iterations": point.newton_iterations,
           "map_evaluations": point.map_evaluations, "stability_map_evaluations": st.map_evaluations,
           "wall_s": time.perf_counter() - wall0}
    log.info("branches %s %s: h = %.3f um, v = %.5f um/s, H_eff = %.3f um, contacts %.2f / %.2f um, "
             "rate %+.4f /s (%s)", reading, branch, point.lam, point.speed, o["effective_height_um"],
             o["contact_bottom_um"], o["contact_top_um"], row["growth_rate_per_s"],
             "stable" if st.stable else "unstable")
    return row, st


def reading_branches(reading: str, sets: dict, *, preset: str = "standard", h_range_um=(4.0, 10.0),
                     ds: float = 0.4, steps: int = 40, count: int = 4, approach_s: float = 60.0,
                     period_s: float = 5.0) -> tuple[list[dict], dict[str, np.ndarray], list[str]]:
    """Both branches of one reading (module docstring). Returns the rows, the modes (by name) and
    notes (how each branch ended)."""
    from cellwet.sim.branches import ChamberFamily, approach, follow_branch, solve_at

    h_lo, h_hi = map(float, h_range_um)
    if not 0 < h_lo < h_hi:
        raise CellwetError(f"branches: h range {h_lo:g}-{h_hi:g} um; expected 0 < h_min < h_max")
    t0 = time.perf_counter()
    bounds = (h_lo - 1e-9, h_hi + 1e-9)
    sym = ChamberFamily(dict(sets), preset=preset, h_max_um=h_hi, period_s=period_s, symmetric=True)
    rows: list[dict] = []
    modes: dict[str, np.ndarray] = {}
    notes: list[str] = []
    p0 = solve_at(sym, approach(sym, h_lo, time_s=approach_s), h_lo)
    # the second point: p0's state carried to h + 1/4 by a short time-stepped approach, then Newton
    p1 = solve_at(sym, approach(sym, h_lo + 0.25, time_s=20.0, start=p0.x), h_lo + 0.25)
    def found(q, what="symmetric"):
        log.info("branches %s %s: a point at h = %.3f um, v = %.5f um/s (%d Newton steps, %d maps, %.0f s)",
                 reading, what, q.lam, q.speed, q.newton_iterations, q.map_evaluations, time.perf_counter() - t0)

    points = follow_branch(sym, p0, p1, h_bounds=bounds, ds=ds, steps=steps, on_point=found)
    notes.append(f"{reading} symmetric branch: {len(points.points)} points, {points.stopped}")
    states = []
    for p in points.points:
        if not bounds[0] <= p.lam <= bounds[1]:
            continue
        row, st = _row(sym, p, reading, "symmetric", count=count, wall0=t0)
        rows.append(row)
        states.append((p, st))
    unstable = [(p, st) for p, st in states if np.isfinite(_odd_rate(st)) and _odd_rate(st) > 0]
    if not unstable:
        notes.append(f"{reading}: no unstable odd mode on the symmetric branch in {h_lo:g}-{h_hi:g} um; "
                     "no lopsided branch sought")
        return rows, modes, notes
    p, st = max(unstable, key=lambda ps: _odd_rate(ps[1]))
    k = int(np.flatnonzero(st.odd_fraction > 0.5)[0])  # the leading odd mode
    mode = st.modes[k]
    modes[f"{reading}_symmetric_h{p.lam:.2f}"] = mode
    full = sym.with_symmetry(False)
    rate = _odd_rate(st)
    seed = p.x.reshape(sym.ny, -1) + 0.02 * mode / max(float(np.abs(mode).max()), 1e-12)
    grow_s = float(min(900.0, max(150.0, 8.0 / rate)))
    x_lop = approach(full, p.lam, time_s=grow_s, start=seed)
    odd_now = full.observe(x_lop, p.lam)["odd_fraction"]
    if odd_now < 1e-2:
        notes.append(f"{reading}: seeded at h = {p.lam:.3f} um (odd rate {rate:+.4f} /s, mode {k}), the state "
                     f"was still symmetric after {grow_s:.0f} s (odd fraction {odd_now:.2e}); no lopsided branch")
        return rows, modes, notes
    q0 = solve_at(full, x_lop, p.lam)
    found = []
    for dh in (0.2, -0.2):
        if not bounds[0] <= p.lam + dh <= bounds[1]:
            continue
        try:
            q1 = solve_at(full, approach(full, p.lam + dh, time_s=20.0, start=q0.x), p.lam + dh)
        except CellwetError as exc:
            notes.append(f"{reading} lopsided branch: no second point at h = {p.lam + dh:.3f} ({exc})")
            continue
        b = follow_branch(full, q0, q1, h_bounds=bounds, ds=ds, steps=steps,
                          on_point=lambda q: found(q, "lopsided"))
        notes.append(f"{reading} lopsided branch from h = {p.lam:.3f} um towards {'+' if dh > 0 else '-'}h: "
                     f"{len(b.points)} points, {b.stopped}")
        found.extend(b.points if not found else b.points[1:])
    for q in sorted(found, key=lambda q: q.lam):
        if bounds[0] <= q.lam <= bounds[1]:
            row, _st = _row(full, q, reading, "lopsided", count=count, wall0=t0)
            rows.append(row)
    return rows, modes, notes


def _odd_rate(st) -> float:
    odd = st.odd_fraction > 0.5
    return float(st.growth_rate_per_s[odd][0]) if odd.any() else math.nan


def _one(args):
    from cellwet.progress import configure_logging

    configure_logging(args.pop("verbosity", 0))
    name, sets = args.pop("reading"), args.pop("sets")
    return reading_branches(name, sets, **args)


def write_branches(readings: dict[str, dict], *, out: str | Path, preset: str = "standard",
                   h_range_um=(4.0, 10.0), ds: float = 0.4, jobs: int = 1, force: bool = False,
                   verbosity: int = 0) -> pd.DataFrame:
    """``cellwet branches``: :func:`reading_branches` for each reading (``jobs`` processes, one
    reading each), written to ``out`` (module docstring); returns the table."""
    from cellwet.report.branch_plots import plot_branches, plot_modes

    if not readings:
        raise CellwetError("branches: no reading given")
    if jobs < 1:
        raise CellwetError(f"branches --jobs {jobs}: expected at least 1")
    t0 = time.perf_counter()
    with OutDir(out, force=force, command="branches") as outp:
        tasks = [dict(reading=name, sets=sets, preset=preset, h_range_um=tuple(h_range_um), ds=ds,
                      verbosity=verbosity) for name, sets in readings.items()]
        if jobs == 1 or len(tasks) == 1:
            results = [_one(dict(t)) for t in tasks]
        else:
            with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
                results = list(pool.map(_one, tasks))
        rows = [r for res in results for r in res[0]]
        modes = {k: v for res in results for k, v in res[1].items()}
        notes = [n for res in results for n in res[2]]
        df = pd.DataFrame(rows, columns=COLUMNS)
        write_csv(outp / "branches.csv", df)
        np.savez_compressed(outp / "modes.npz", **modes)
        plot_branches(df, outp / "branches.png")
        if modes:
            plot_modes(modes, outp / "modes.png")
        cols = {"reading": "{reading}", "branch": "{branch}", "h (um)": "{h_um:.3f}",
                "speed (um/s)": "{speed_um_per_s:.5f}", "H_eff (um)": "{effective_height_um:.3f}",
                "bottom/top contact": "{contact_ratio_bottom_over_top:.3f}",
                "leading rate (1/s)": "{growth_rate_per_s:+.4f}", "odd rate (1/s)": "{odd_growth_rate_per_s:+.4f}",
                "stable": "{stable}"}
        text = ("# Chamber branches, 30/30 pN\n\n" + "\n".join(f"- {n}" for n in notes) + "\n\n"
                + markdown_table(df, cols) + "\n")
        atomic_write_text(outp / "branches.md", text)
        write_json(outp / "run.json", provenance(command="branches", readings=readings, preset=preset,
                                                  h_range_um=list(h_range_um), ds=ds, jobs=jobs, notes=notes,
                                                  wall_s=time.perf_counter() - t0))
    return df
