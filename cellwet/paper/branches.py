"""``cellwet branches``: the 30/30 pN chamber's steady states as branches in the chamber height, per
reading: the mirror-symmetric branch and, where it is unstable, the lopsided branch, each point
with its stability (docs/continuation.md, "Branches").

For each reading (a table of ``cellwet/paper/readings.toml`` or one given as KEY=VALUE sets):

1. the symmetric branch at the heights ``h_values_um`` by natural continuation (each height from
   the previous one's state: a short time-stepped approach, then Newton on the mirror-projected
   map), or, with ``arclength``, by pseudo-arclength continuation in h from the lowest height
   (:func:`cellwet.sim.branches.follow_branch`; at ``standard`` it stops within a micron: the
   discrete branch snakes, docs/continuation.md);
2. at every point the leading multipliers of the full map (:func:`cellwet.sim.branches.stability`):
   the leading growth rate, the leading odd (symmetry-breaking) rate, stable or not;
3. at each height where the symmetric state has an unstable odd mode (largest rate first): the
   symmetric state plus that mode, time-stepped until it is lopsided, solved by Newton without the
   projection and continued to the other heights both ways until it is symmetric again (it met
   the symmetric branch) or Newton fails.

4. between two computed heights where a symmetric verdict changes (both confirmed on the map): the
   bifurcation, located to ``locate_tol_um`` on the class's growth rate (:func:`locate_bifurcations`).

Outputs: ``branches.csv`` (one row per state), ``bifurcations.csv`` (one row per crossing),
``branches.md``, ``branches.png`` (speed, H_eff and
the shorter / longer contact against h; solid stable, dashed unstable, x where the map did not
confirm the verdict; where any state was found), ``modes.png`` and ``modes.npz`` (the leading
unstable odd mode at each seeded height; where there is one), ``run.json``.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import OutDir, markdown_table, provenance, write_csv, write_json, atomic_write_text
from cellwet.parallel import ordered_map, process_pool

log = logging.getLogger(__name__)

COLUMNS = ["reading", "branch", "h_um", "speed_um_per_s", "effective_height_um", "contact_bottom_um",
           "contact_top_um", "contact_ratio_bottom_over_top", "odd_fraction", "pieces", "growth_rate_per_s",
           "leading_mode_odd", "odd_growth_rate_per_s", "stable", "leading_multiplier", "power_multiplier",
           "verified", "odd_multiplier_on_map", "odd_power_spread", "residual", "newton_iterations",
           "map_evaluations", "stability_map_evaluations", "wall_s"]


def _seen_on_map(family, x, h_um: float, st, k: int, *, g0) -> tuple[float, bool | None]:
    """Arnoldi's multiplier k checked on the nonlinear map: a real one by :func:`power_check` (two maps
    of its mode), a complex pair by :func:`pair_check` (the plane of its vector's real and imaginary
    parts mapped, within 10% residual). Returns the modulus the map shows and whether it is within 5%
    of Arnoldi's (None where the pair spans no plane). ``g0``: ``x``'s image under the map
    (:func:`cellwet.sim.branches.image`)."""
    from cellwet.sim.branches import pair_check, power_check

    mu = complex(st.mu[k])
    if abs(mu.imag) < 1e-6 * max(abs(mu), 1e-300):
        seen = power_check(family, x, h_um, st.modes[k], g0=g0)
        return seen, bool(abs(seen / mu.real - 1) < 0.05)
    try:
        pair, residual = pair_check(family, x, h_um, st.vectors[:, k], g0=g0)
    except CellwetError:
        return math.nan, None
    return abs(pair), bool(abs(abs(pair) / abs(mu) - 1) < 0.05 and residual < 0.1)


def _odd_seed(family, x: np.ndarray) -> np.ndarray:
    """An odd field on the grid of ``x`` (where Arnoldi found no odd mode to start from): a ramp in y,
    mirrored to minus itself."""
    from cellwet.sim.branches import mirror

    ramp = np.outer(np.linspace(-1.0, 1.0, family.ny), np.ones(np.size(x) // family.ny))
    return ramp - mirror(ramp)


def _row(family, point, reading: str, branch: str, *, count: int, wall0: float):
    from cellwet.sim.branches import image, odd_power_iteration, stability

    o = family.observe(point.x, point.lam)
    family.settle_velocity(point.x, point.lam)  # the map of this point (its own velocity start)
    g0 = image(family, point.x, point.lam)  # the base of every check on the map below
    for attempt, (fd, seed) in enumerate(((1e-6, 0), (1e-5, 1))):
        st = stability(family, point.x, point.lam, count=count, fd_rel_step=fd, seed=seed)
        mu0 = complex(st.mu[0])
        power, confirmed = _seen_on_map(family, point.x, point.lam, st, 0, g0=g0)
        if confirmed:
            break
        if attempt == 0:  # once more, with a larger difference step and another start vector
            log.info("branches %s %s: h = %.3f um, Arnoldi's multiplier %.4f not seen on the map (%.4f); "
                     "again with another difference step", reading, branch, point.lam, abs(mu0), power)
    odd = st.odd_fraction > 0.5
    mu_odd, spread = math.nan, math.nan
    if branch == "symmetric":  # the odd subspace measured on the map itself, whatever Arnoldi found
        start = st.modes[int(np.flatnonzero(odd)[0])] if odd.any() else _odd_seed(family, point.x)
        try:
            mu_odd, spread = odd_power_iteration(family, point.x, point.lam, start, g0=g0)
        except CellwetError as exc:
            log.info("branches %s: h = %.3f um: no odd power iteration (%s)", reading, point.lam, exc)
    ratio = o["contact_bottom_um"] / o["contact_top_um"] if o["contact_top_um"] > 0 else math.inf
    row = {"reading": reading, "branch": branch, "h_um": point.lam, "speed_um_per_s": point.speed,
           "effective_height_um": o["effective_height_um"], "contact_bottom_um": o["contact_bottom_um"],
           "contact_top_um": o["contact_top_um"], "contact_ratio_bottom_over_top": ratio,
           "odd_fraction": o["odd_fraction"], "pieces": int(o["pieces"]),
           "growth_rate_per_s": float(st.growth_rate_per_s[0]),
           "leading_mode_odd": bool(odd[0]),
           "odd_growth_rate_per_s": _odd_rate(st),
           "stable": st.stable, "leading_multiplier": abs(mu0), "power_multiplier": power,
           # None: the check could not be made (a complex pair whose vector spans no plane)
           "verified": confirmed,
           "odd_multiplier_on_map": mu_odd, "odd_power_spread": spread, "residual": point.residual,
           "newton_iterations": point.newton_iterations,
           "map_evaluations": point.map_evaluations, "stability_map_evaluations": st.map_evaluations,
           "wall_s": time.perf_counter() - wall0}
    log.info("branches %s %s: h = %.3f um, v = %.5f um/s, H_eff = %.3f um, contacts %.2f / %.2f um, "
             "rate %+.4f /s (%s; multiplier %.4f, on the map %.4f)", reading, branch, point.lam, point.speed,
             o["effective_height_um"], o["contact_bottom_um"], o["contact_top_um"], row["growth_rate_per_s"],
             "stable" if st.stable else "unstable", abs(mu0), power)
    return row, st


def _scan(family, h_values, *, start: np.ndarray | None, approach_s: float, notes: list[str], what: str,
          keep=None, start_h_um: float | None = None):
    """Natural continuation over ``h_values`` in order: each point from the previous one's state
    (20 s of time-stepping at the new height, then Newton), or from the scene's bridge where there is
    none; a height where Newton fails is noted and the next starts afresh. ``keep(point)`` False
    ends the scan (a lopsided state that became symmetric)."""
    from cellwet.sim.branches import approach, solve_at

    out, x, x_h = [], start, start_h_um
    for h in h_values:
        try:
            x0 = approach(family, h, time_s=approach_s if x is None else 20.0, start=x, start_h_um=x_h)
            p = solve_at(family, x0, h)
        except CellwetError as exc:
            notes.append(f"{what}: no steady state at h = {h:.3f} um ({exc})")
            x = None
            if keep is not None:
                break
            continue
        if keep is not None and not keep(p):
            notes.append(f"{what}: symmetric again at h = {h:.3f} um (merged with the symmetric branch)")
            break
        out.append(p)
        x, x_h = p.x, h
    return out


def reading_branches(reading: str, sets: dict, *, preset: str = "standard", h_values_um=(4, 5, 6, 7, 8, 9, 10),
                     arclength: bool = False, ds: float = 0.4, steps: int = 40, count: int = 4,
                     approach_s: float = 60.0, period_s: float = 5.0, locate_tol_um: float = 0.05
                     ) -> tuple[list[dict], dict[str, np.ndarray], list[str], list[dict]]:
    """Both branches of one reading (module docstring) at the heights ``h_values_um`` (natural
    continuation; with ``arclength`` the symmetric branch is followed by pseudo-arclength
    continuation from the lowest height instead, and its points are the rows), and where the
    symmetric branch changes stability (:func:`locate_bifurcations`, to ``locate_tol_um``; with
    ``arclength`` also its folds, :func:`cellwet.sim.bifurcation.fold_on_branch`). Returns the rows,
    the modes (by name), notes (how each branch ended) and the bifurcations."""
    from cellwet.sim.bifurcation import fold_on_branch
    from cellwet.sim.branches import ChamberFamily, approach, follow_branch, solve_at

    hs = sorted(float(h) for h in h_values_um)
    if len(hs) < 2 or hs[0] <= 0 or len(set(hs)) < len(hs):
        raise CellwetError(f"branches: heights {hs}; expected at least two distinct heights above 0 um")
    t0 = time.perf_counter()
    # the rows: the preset's spacing at h = 10 um (or the tallest height asked for, if taller), so that
    # a state at a given height does not depend on which other heights are asked for
    sym = ChamberFamily(dict(sets), preset=preset, h_max_um=max(10.0, hs[-1]), period_s=period_s, symmetric=True)
    full = sym.with_symmetry(False)
    rows: list[dict] = []
    modes: dict[str, np.ndarray] = {}
    notes: list[str] = []
    if arclength:
        p0 = solve_at(sym, approach(sym, hs[0], time_s=approach_s), hs[0])
        p1 = solve_at(sym, approach(sym, hs[0] + 0.25, time_s=20.0, start=p0.x), hs[0] + 0.25)
        b = follow_branch(sym, p0, p1, h_bounds=(hs[0] - 1e-9, hs[-1] + 1e-9), ds=ds, steps=steps)
        notes.append(f"{reading} symmetric branch (pseudo-arclength): {len(b.points)} points, {b.stopped}")
        points = [p for p in b.points if hs[0] - 1e-9 <= p.lam <= hs[-1] + 1e-9]
    else:
        points = _scan(sym, hs, start=None, approach_s=approach_s, notes=notes, what=f"{reading} symmetric")
    states = []
    for p in points:
        row, st = _row(sym, p, reading, "symmetric", count=count, wall0=t0)
        rows.append(row)
        states.append((p, st))
    unstable = [(p, st) for p, st in states if np.isfinite(_odd_rate(st)) and _odd_rate(st) > 0]
    if not states:
        notes.append(f"{reading}: Newton found no symmetric state at any height asked for; no lopsided branch sought")
        return rows, modes, notes, []
    bifurcations = locate_bifurcations(sym, list(rows), states, reading, lam_tol_um=locate_tol_um, count=count,
                                       notes=notes)
    if arclength and len(points) >= 3:
        # arclength along the branch (the continuation's own weighted norm) as the monotonic coordinate
        seg = [math.sqrt(float(np.mean((b.x - a.x) ** 2)) + (b.lam - a.lam) ** 2) for a, b in zip(points, points[1:])]
        fold = fold_on_branch([p.lam for p in points], np.concatenate([[0.0], np.cumsum(seg)]))
        if fold is not None:
            lam_f, _s_f, k = fold
            near = [q.lam for q in points[k - 1:k + 2]] + [lam_f]
            bifurcations.append({"reading": reading, "kind": "fold", "mode": "even", "h_um": lam_f,
                                 "h_low_um": min(near), "h_high_um": max(near),
                                 "rate_low_per_s": math.nan, "rate_high_per_s": math.nan,
                                 "multiplier_real": math.nan, "multiplier_imag": math.nan,
                                 "cycle_period_s": math.nan, "located": True, "evaluations": 0,
                                 "message": "the parabola through the three points around the turn in h",
                                 "evidence": "; ".join(f"{q.lam:.4f} um" for q in points[k - 1:k + 2])})
            notes.append(f"{reading}: the symmetric branch turns (a fold) at h = {lam_f:.3f} um")
    if not unstable:
        notes.append(f"{reading}: no unstable odd mode on the symmetric branch at the heights computed; "
                     "no lopsided branch sought")
        return rows, modes, notes, bifurcations
    done: set[float] = set()
    for p, st in sorted(unstable, key=lambda ps: -_odd_rate(ps[1])):
        if round(p.lam, 6) in done:
            continue
        k = int(np.flatnonzero(st.odd_fraction > 0.5)[0])  # the leading odd mode
        mode = st.modes[k]
        rate = _odd_rate(st)
        modes[f"{reading}_symmetric_h{p.lam:.2f}"] = mode
        seed = p.x.reshape(sym.ny, -1) + 0.02 * mode / max(float(np.abs(mode).max()), 1e-12)
        grow_s = float(min(900.0, max(150.0, 8.0 / rate)))
        x_lop = approach(full, p.lam, time_s=grow_s, start=seed)
        odd_now = full.observe(x_lop, p.lam)["odd_fraction"]
        if odd_now < 1e-2:
            notes.append(f"{reading}: seeded at h = {p.lam:.3f} um (odd rate {rate:+.4f} /s), still symmetric "
                         f"after {grow_s:.0f} s (odd fraction {odd_now:.2e}); no lopsided state there")
            done.add(round(p.lam, 6))
            continue
        notes.append(f"{reading}: lopsided state seeded at h = {p.lam:.3f} um (odd rate {rate:+.4f} /s, "
                     f"{grow_s:.0f} s of time-stepping, odd fraction {odd_now:.3f})")

        def lopsided(q):
            return full.observe(q.x, q.lam)["odd_fraction"] > 2e-3

        up = [h for h in hs if h > p.lam + 1e-9]
        down = [h for h in reversed(hs) if h < p.lam - 1e-9]
        here = _scan(full, [p.lam], start=x_lop, approach_s=20.0, notes=notes, what=f"{reading} lopsided",
                     keep=lopsided, start_h_um=p.lam)
        if not here:
            done.add(round(p.lam, 6))
            continue
        found = list(here)
        for side in (up, down):
            found += _scan(full, [h for h in side if round(h, 6) not in done], start=here[0].x, approach_s=20.0,
                           notes=notes, what=f"{reading} lopsided", keep=lopsided, start_h_um=p.lam)
        for q in sorted(found, key=lambda q: q.lam):
            if round(q.lam, 6) in done:
                continue
            done.add(round(q.lam, 6))
            row, _st = _row(full, q, reading, "lopsided", count=count, wall0=t0)
            rows.append(row)
    return rows, modes, notes, bifurcations


def _odd_rate(st) -> float:
    return _class_rate(st, odd=True)


def _class_rate(st, *, odd: bool) -> float:
    """The leading growth rate among the odd (``odd``) or the even modes of a symmetric state's
    spectrum (NaN where Arnoldi found none of that class)."""
    sel = (st.odd_fraction > 0.5) == odd
    return float(st.growth_rate_per_s[sel][0]) if sel.any() else math.nan


#: power iteration on the odd part has settled where its multiplier moved by less than this over three maps
POWER_SPREAD_TOL = 0.02


def _row_rate(row: dict, st, *, odd: bool, period_s: float) -> float:
    """A symmetric row's rate for the class (odd or even): for the odd modes the map's own power iteration
    where it settled, else Arnoldi's where the row's verdict was not refuted on the map; NaN otherwise."""
    if odd:
        mu, spread = row.get("odd_multiplier_on_map", math.nan), row.get("odd_power_spread", math.nan)
        if np.isfinite(mu) and mu > 0 and spread <= POWER_SPREAD_TOL:
            return math.log(mu) / period_s
    return _class_rate(st, odd=odd) if row["verified"] is not False else math.nan


def _class_multiplier(st, *, odd: bool) -> complex:
    sel = (st.odd_fraction > 0.5) == odd
    return complex(st.mu[sel][0]) if sel.any() else complex(math.nan)


BIFURCATION_COLUMNS = ["reading", "kind", "mode", "h_um", "h_low_um", "h_high_um", "rate_low_per_s",
                       "rate_high_per_s", "multiplier_real", "multiplier_imag", "cycle_period_s", "located",
                       "evaluations", "message", "evidence"]


def locate_bifurcations(family, rows: list[dict], states: list, reading: str, *, lam_tol_um: float,
                        count: int = 4, notes: list[str]) -> list[dict]:
    """Where the symmetric branch changes stability between two computed heights, for the odd modes
    (symmetry-breaking: a pitchfork through a real multiplier, a Hopf point through a complex pair)
    and for the even ones (a fold or branch point, or a Hopf point), the kind by the crossing
    multiplier (:func:`cellwet.sim.bifurcation.crossing_kind`): a bracket of heights whose rates
    are known (:func:`_row_rate`), narrowed to ``lam_tol_um`` by
    :func:`cellwet.sim.bifurcation.locate_crossing` on the class's leading growth rate. Each
    evaluation: the symmetric state at that height from the nearest state found below it (or above,
    where Newton fails from below), its spectrum, and a rate the map itself confirms (for the odd
    modes the odd power iteration where it settles, else Arnoldi's multiplier checked on the map);
    one not confirmed ends the search with the bracket it has. ``lam_tol_um = 0``: the brackets
    only. Returns one row per crossing (:data:`BIFURCATION_COLUMNS`), its ``evidence`` every
    evaluation's rate, multiplier and how it was confirmed."""
    from cellwet.sim.bifurcation import crossing_kind, locate_crossing, stability_changes
    from cellwet.sim.branches import approach, image, odd_power_iteration, solve_at, stability

    known = [(p.lam, p.x) for p, _st in states]
    out = []
    for odd in (True, False):
        what = "odd" if odd else "even"
        h = [r["h_um"] for r in rows]
        sig = [_row_rate(r, st, odd=odd, period_s=family.period_s) for r, (_p, st) in zip(rows, states)]
        for a, b in stability_changes(h, sig):
            unstable_side = states[a][1] if sig[a] > 0 else states[b][1]
            mu_unstable = _class_multiplier(unstable_side, odd=odd)
            evaluations = 0
            evidence: list[str] = []

            def sigma(h_um: float) -> float:
                nonlocal evaluations, mu_unstable
                evaluations += 1
                # from the nearest state found below h and, where Newton fails from there, above it
                below = [hx for hx in known if hx[0] < h_um]
                above = [hx for hx in known if hx[0] > h_um]
                starts = [max(below, key=lambda hx: hx[0])] if below else []
                starts += [min(above, key=lambda hx: hx[0])] if above else []
                starts.sort(key=lambda hx: abs(hx[0] - h_um))
                p, failed = None, []
                for h0, x0 in starts:
                    try:
                        p = solve_at(family, approach(family, h_um, time_s=20.0, start=x0, start_h_um=h0), h_um)
                        break
                    except CellwetError as exc:
                        failed.append(f"from {h0:.3f} um: {exc}")
                if p is None:
                    raise CellwetError("; ".join(failed) or "no state to start from")
                known.append((p.lam, p.x))
                family.settle_velocity(p.x, h_um)
                g0 = image(family, p.x, h_um)
                st = stability(family, p.x, h_um, count=count)
                sel = np.flatnonzero((st.odd_fraction > 0.5) == odd)
                if not len(sel):
                    raise CellwetError(f"no {what} mode among the {count} leading multipliers")
                k = int(sel[0])
                mu = complex(st.mu[k])
                rate = float(st.growth_rate_per_s[k])
                real = abs(mu.imag) < 1e-6 * abs(mu)
                if odd:  # the odd subspace on the map itself first (it stays odd); Arnoldi where that does not settle
                    mu_p, spread = odd_power_iteration(family, p.x, h_um, st.modes[k], g0=g0)
                    if spread <= POWER_SPREAD_TOL:
                        return _note_rate(complex(mu_p), math.log(mu_p) / family.period_s, h_um,
                                          "power iteration on the map")
                seen, confirmed = _seen_on_map(family, p.x, h_um, st, k, g0=g0)
                if not confirmed:
                    raise CellwetError(f"the {what} multiplier {abs(mu):.4f}{'' if real else ' (a complex pair)'} "
                                       f"not confirmed on the map ({seen:.4f})"
                                       + (f", and power iteration on the odd part did not settle ({mu_p:.4f}, "
                                          f"spread {spread:.3f})" if odd else ""))
                return _note_rate(mu, rate, h_um, "Arnoldi, confirmed on the map")

            def _note_rate(mu: complex, rate: float, h_um: float, how: str) -> float:
                nonlocal mu_unstable
                if rate > 0:
                    mu_unstable = mu
                evidence.append(f"{h_um:.4f} um: {rate:+.5f} /s, mu = {mu.real:.4f}{mu.imag:+.4f}i ({how})")
                log.info("branches %s: %s rate at h = %.4f um: %+.5f /s (%s)", reading, what, h_um, rate, how)
                return rate

            if lam_tol_um > 0:
                c = locate_crossing(sigma, h[a], h[b], sigma_a=sig[a], sigma_b=sig[b], lam_tol=lam_tol_um)
                lo, hi, slo, shi, est, located, msg = (c.lam_low, c.lam_high, c.sigma_low, c.sigma_high, c.lam,
                                                      c.converged, c.message)
            else:
                lo, hi = sorted((h[a], h[b]))
                slo, shi = (sig[a], sig[b]) if h[a] < h[b] else (sig[b], sig[a])
                est, located, msg = lo - slo * (hi - lo) / (shi - slo), False, "bracket only (no location asked)"
            kind = crossing_kind(mu_unstable, odd=odd)
            arg = abs(math.atan2(mu_unstable.imag, mu_unstable.real))  # the cycle's phase per map
            out.append({"reading": reading, "kind": kind, "mode": what, "h_um": est, "h_low_um": lo,
                        "h_high_um": hi, "rate_low_per_s": slo, "rate_high_per_s": shi,
                        "multiplier_real": mu_unstable.real, "multiplier_imag": mu_unstable.imag,
                        "cycle_period_s": 2 * math.pi * family.period_s / arg if kind == "hopf" and arg > 0
                        else math.nan, "located": located, "evaluations": evaluations, "message": msg,
                        "evidence": "; ".join(evidence)})
            notes.append(f"{reading}: {kind} ({what} mode) at h = {est:.3f} um, within [{lo:.3f}, {hi:.3f}] um "
                         f"({evaluations} states more; {msg})")
    if not out:
        notes.append(f"{reading}: no change of the symmetric state's stability bracketed between the heights "
                     "computed (counting the verdicts confirmed on the map and the settled odd power iterations)")
    return out


def _one(args):
    from cellwet.progress import configure_logging

    configure_logging(args.pop("verbosity", 0))
    name, sets = args.pop("reading"), args.pop("sets")
    return reading_branches(name, sets, **args)


def check_reading_sets(reading: str, sets: dict, *, preset: str, h_values_um) -> float:
    """The adhesion (pN, both faces) of a reading's chamber, after its scene is built at the lowest
    and the highest height asked for, so that a bad value is refused in one line before anything is
    computed (inside the scan it would read as "no steady state"). Refused too: a chamber whose
    faces differ in adhesion (the symmetric branch is the mirror-symmetric one) and a frame other
    than the co-moving one (the travelling-wave map is its)."""
    from cellwet.sim.branches import ChamberFamily
    from cellwet.sim.params import check_memory

    hs = sorted(float(h) for h in h_values_um)
    family = ChamberFamily(dict(sets), preset=preset, h_max_um=max(10.0, hs[-1]), symmetric=True)
    scenes = [family.scene(h) for h in (hs[0], hs[-1])]
    check_memory(scenes[-1].numerics)  # the tallest box; the map and Arnoldi hold tens of states beside it
    p, n = scenes[0].params, scenes[0].numerics
    if p.adhesion_top_pN != p.adhesion_pN:
        raise CellwetError(f"branches, reading {reading}: adhesion {p.adhesion_pN:g} pN at the bottom and "
                           f"{p.adhesion_top_pN:g} pN at the top; the branches are those of a mirror-symmetric "
                           "chamber: set adhesion_pN and adhesion_top_pN to the same value")
    if n.frame != "comoving":
        raise CellwetError(f"branches, reading {reading}: frame = {n.frame!r}; the travelling-wave map "
                           "runs in the co-moving frame (frame=comoving)")
    return float(p.adhesion_pN)


def write_branches(readings: dict[str, dict], *, out: str | Path, preset: str = "standard",
                   h_values_um=(4, 5, 6, 7, 8, 9, 10), arclength: bool = False, ds: float = 0.4, jobs: int = 1,
                   locate_tol_um: float = 0.05, force: bool = False, verbosity: int = 0) -> pd.DataFrame:
    """``cellwet branches``: :func:`reading_branches` for each reading (``jobs`` processes, one
    reading each), written to ``out`` (module docstring); returns the table."""
    from cellwet.report.branch_plots import plot_branches, plot_modes

    if not readings:
        raise CellwetError("branches: no reading given")
    if jobs < 1:
        raise CellwetError(f"branches --jobs {jobs}: expected at least 1")
    if not (locate_tol_um >= 0 and math.isfinite(locate_tol_um)):
        raise CellwetError(f"branches --locate-tol-um {locate_tol_um}: expected a finite number >= 0 "
                           "(0: the brackets only)")
    adhesion = {name: check_reading_sets(name, sets, preset=preset, h_values_um=h_values_um)
                for name, sets in readings.items()}
    t0 = time.perf_counter()
    with OutDir(out, force=force, command="branches") as outp:
        tasks = [dict(reading=name, sets=sets, preset=preset, h_values_um=tuple(h_values_um), arclength=arclength,
                      ds=ds, locate_tol_um=locate_tol_um, verbosity=verbosity) for name, sets in readings.items()]
        if jobs == 1 or len(tasks) == 1:
            results = [_one(dict(t)) for t in tasks]
        else:
            with process_pool(min(jobs, len(tasks))) as pool:
                results = list(ordered_map(pool, _one, tasks))
        rows = [r for res in results for r in res[0]]
        modes = {k: v for res in results for k, v in res[1].items()}
        notes = [n for res in results for n in res[2]]
        bif = pd.DataFrame([b for res in results for b in res[3]], columns=BIFURCATION_COLUMNS)
        df = pd.DataFrame(rows, columns=COLUMNS)
        write_csv(outp / "branches.csv", df)
        write_csv(outp / "bifurcations.csv", bif)
        if len(df):
            plot_branches(df, outp / "branches.png", bifurcations=bif)
        if modes:
            np.savez_compressed(outp / "modes.npz", **modes)
            plot_modes(modes, outp / "modes.png")
        cols = {"reading": "{reading}", "branch": "{branch}", "h (um)": "{h_um:.3f}",
                "speed (um/s)": "{speed_um_per_s:.5f}", "H_eff (um)": "{effective_height_um:.3f}",
                "bottom/top contact": "{contact_ratio_bottom_over_top:.3f}",
                "leading rate (1/s)": "{growth_rate_per_s:+.4f}", "odd rate (1/s)": "{odd_rate}",
                "stable": "{stable}", "checked on the map": "{check}", "odd multiplier on the map": "{odd_map}"}
        shown = df.assign(
            odd_map=[f"{m:.4f}" + ("" if sp <= POWER_SPREAD_TOL else f" (not settled, spread {sp:.2f})")
                     if np.isfinite(m) else "" for m, sp in zip(df.odd_multiplier_on_map, df.odd_power_spread)],
            odd_rate=[f"{r:+.4f}" if np.isfinite(r) else "no odd mode found" for r in df.odd_growth_rate_per_s],
            check=["not checked (a pair spanning no plane)" if v is None or v != v else ("confirmed" if v else
                   f"not confirmed (Arnoldi {m:.3f}, the map {p:.3f})")
                   for v, m, p in zip(df.verified, df.leading_multiplier, df.power_multiplier)])
        pairs = sorted({f"{a:g}/{a:g} pN" for a in adhesion.values()})
        text = (f"# Chamber branches, {', '.join(pairs)}\n\n" + "\n".join(f"- {n}" for n in notes) + "\n\n"
                + markdown_table(shown, cols) + "\n")
        if len(bif):
            bcols = {"reading": "{reading}", "kind": "{kind}", "mode": "{mode}", "h (um)": "{h_um:.3f}",
                     "bracket (um)": "[{h_low_um:.3f}, {h_high_um:.3f}]", "located": "{located}",
                     "states computed": "{evaluations}", "how it ended": "{message}"}
            text += ("\n## Where the symmetric branch changes stability\n\n" + markdown_table(bif, bcols) + "\n")
        atomic_write_text(outp / "branches.md", text)
        write_json(outp / "run.json", provenance(command="branches", readings=readings, preset=preset,
                                                  h_values_um=list(h_values_um), arclength=arclength, ds=ds,
                                                  locate_tol_um=locate_tol_um,
                                                  jobs=jobs, notes=notes,
                                                  wall_s=time.perf_counter() - t0))
    return df
