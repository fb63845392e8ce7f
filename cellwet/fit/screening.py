r"""Which parameters matter: Morris elementary-effects screening of the chamber model (docs/fit.md).

Morris's one-at-a-time design (Morris 1991; the trajectory form of Campolongo, Cariboni & Saltelli
2007): each of ``n_trajectories`` trajectories starts at a random point of a ``n_levels``-level grid
of the unit cube of the k parameters and moves one parameter at a time by
:math:`\Delta = p / (2 (p - 1))` (p levels), in a random order and direction, so it has k + 1
points. The elementary effect of parameter i on an output y at one step is

.. math::

    EE_i = \frac{y(x + \Delta e_i) - y(x)}{\Delta},

in units of y per full range of parameter i (the unit cube's coordinate is the parameter's
position in its range). Over the trajectories, :math:`\mu^* = \mathrm{mean}|EE_i|` ranks the
parameters by their overall influence, :math:`\sigma = \mathrm{sd}(EE_i)` (ddof 1) measures
non-linearity and interactions, and :math:`\mu` (signed mean) the direction. The table divides
:math:`\mu^*` by the output's mean over the design (``mu_star_relative``: the fractional change of
the output when the parameter crosses its range) so that speed and contact ratio compare.

Every point is run at every chamber height through a forward model of :mod:`cellwet.fit.forward`
(the cached sweep runner: :class:`~cellwet.fit.forward.SweepForward`). A run that failed or did not
reach its steady state gives no value, and an elementary effect that needs it is left out and
counted (``n_effects``). Written with numpy only (SALib is not a dependency).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

# the screened parameters and their plausible ranges: the adhesions span the paper's Fig. 2 / 3c,d
# sweeps (10-40 pN) and a bit beyond, the others a factor of 2 either side of the default
# (docs/model.md's Table S1: eta_a 250 pN, friction 5 Pa s/um, viscosity 100 pN s/um, gamma 20 pN)
SCREEN_RANGES = {
    "adhesion_pN": (10.0, 50.0),
    "adhesion_top_pN": (10.0, 50.0),
    "protrusion_coefficient": (125.0, 500.0),
    "friction_Pa_s_per_um": (2.5, 10.0),
    "viscosity_pN_s_per_um": (50.0, 200.0),
    "tension_pN": (10.0, 40.0),
}
SCREEN_HEIGHTS_UM = (5.0, 7.0, 10.0)
SCREEN_OBSERVABLES = ("speed_um_per_s", "contact_ratio_bottom_over_top")


def morris_trajectories(k: int, n_trajectories: int, *, n_levels: int = 4,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Morris trajectories in the unit cube.

    Parameters
    ----------
    k
        Number of parameters.
    n_trajectories
        Number of trajectories r (each has k + 1 points).
    n_levels
        Grid levels p (even; Delta = p / (2 (p - 1))).
    rng
        The random generator (start points, orders, directions).

    Returns
    -------
    points : ndarray, shape (r, k + 1, k)
        The trajectories' points, in [0, 1].
    moved : ndarray, shape (r, k)
        ``moved[t, j]``: the parameter that step j of trajectory t changes (from point j to j + 1).
    """
    if n_levels < 2 or n_levels % 2:
        raise ValueError(f"n_levels = {n_levels}; expected an even number >= 2")
    delta = n_levels / (2.0 * (n_levels - 1))
    # start levels: those from which +Delta stays inside [0, 1]
    starts = np.arange(n_levels // 2) / (n_levels - 1)
    pts = np.empty((n_trajectories, k + 1, k))
    moved = np.empty((n_trajectories, k), int)
    for t in range(n_trajectories):
        x = rng.choice(starts, size=k)
        up = rng.random(k) < 0.5
        x = np.where(up, x, x + delta)  # a parameter that steps down starts Delta above its level
        order = rng.permutation(k)
        pts[t, 0] = x
        for j, i in enumerate(order):
            x = x.copy()
            x[i] = x[i] + delta if up[i] else x[i] - delta
            pts[t, j + 1] = x
        moved[t] = order
    return pts, moved


def elementary_effects(points: np.ndarray, moved: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The elementary effects (r x k; NaN where a run gave no value) of one output.

    ``points`` (r, k + 1, k) in unit-cube coordinates, ``moved`` (r, k), ``y`` (r, k + 1)."""
    r, k1, k = points.shape
    ee = np.full((r, k), np.nan)
    for t in range(r):
        for j in range(k):
            i = moved[t, j]
            dx = points[t, j + 1, i] - points[t, j, i]
            ee[t, i] = (y[t, j + 1] - y[t, j]) / dx
    return ee


def morris_statistics(ee: np.ndarray, names, *, output_mean: float) -> pd.DataFrame:
    """Per parameter: mu* (mean |EE|), mu (signed), sigma (ddof 1), the number of effects and mu*
    relative to ``output_mean``; sorted by mu*, with the rank (1 = most influential)."""
    rows = []
    for i, n in enumerate(names):
        e = ee[:, i][np.isfinite(ee[:, i])]
        rows.append(dict(parameter=n, n_effects=len(e),
                         mu_star=float(np.mean(np.abs(e))) if len(e) else np.nan,
                         mu=float(np.mean(e)) if len(e) else np.nan,
                         sigma=float(np.std(e, ddof=1)) if len(e) > 1 else np.nan))
    out = pd.DataFrame(rows)
    out["mu_star_relative"] = out["mu_star"] / abs(output_mean) if output_mean else np.nan
    out = out.sort_values("mu_star", ascending=False, na_position="last").reset_index(drop=True)
    out["rank"] = np.arange(1, len(out) + 1)
    return out


def _value(r: dict, observable: str) -> float:
    if r.get("error") or not r.get("steady"):
        return np.nan
    if observable == "contact_ratio_bottom_over_top":
        lb, lt = r.get("contact_length_bottom_um"), r.get("contact_length_top_um")
        return float(lb) / float(lt) if lb is not None and lt else np.nan
    v = r.get(observable)
    return float(v) if v is not None and np.isfinite(v) else np.nan


def morris_screening(forward, *, ranges: dict | None = None, heights_um=SCREEN_HEIGHTS_UM,
                     n_trajectories: int = 4, n_levels: int = 4, fixed: dict | None = None,
                     rng: np.random.Generator) -> dict:
    """Morris screening of the chamber model's speed and contact ratio, per chamber height.

    Parameters
    ----------
    forward
        A forward model (:mod:`cellwet.fit.forward`): a list of chamber settings in, results out.
    ranges
        ``{scene key: (min, max)}``; default :data:`SCREEN_RANGES`.
    heights_um
        The chamber heights; each design point runs at each.
    n_trajectories, n_levels
        The Morris design (r trajectories of k + 1 points, p levels).
    fixed
        Other chamber settings for every run (e.g. ``{"max_time_s": 600.0}``).
    rng
        The random generator of the design.

    Returns
    -------
    dict
        ``table`` (DataFrame: per height, observable and parameter the statistics of
        :func:`morris_statistics`), ``runs`` (DataFrame: every run's settings and values),
        ``n_runs``, ``n_runs_without_value`` and ``wall_s``.
    """
    t0 = time.perf_counter()
    ranges = dict(SCREEN_RANGES if ranges is None else ranges)
    names = list(ranges)
    lo = np.array([ranges[n][0] for n in names], float)
    hi = np.array([ranges[n][1] for n in names], float)
    unit, moved = morris_trajectories(len(names), n_trajectories, n_levels=n_levels, rng=rng)
    x = lo + unit * (hi - lo)
    flat = x.reshape(-1, len(names))
    points, meta = [], []
    for h in heights_um:
        for q, row in enumerate(flat):
            points.append({**(fixed or {}), **dict(zip(names, row.tolist())), "chamber_height_um": float(h)})
            meta.append(dict(chamber_height_um=float(h), point=q))
    results = forward(points)
    runs = pd.DataFrame([{**m, **{n: p[n] for n in names},
                          **{o: _value(r, o) for o in SCREEN_OBSERVABLES},
                          "steady": bool(r.get("steady")), "error": str(r.get("error", "") or ""),
                          "stop_reason": " ".join(str(r.get("stop_reason", "")).split())[:120],
                          "wall_s": float(r.get("wall_s", 0.0) or 0.0)}
                         for m, p, r in zip(meta, points, results)])
    tables = []
    for h in heights_um:
        sub = runs[runs["chamber_height_um"] == float(h)].sort_values("point")
        for o in SCREEN_OBSERVABLES:
            y = sub[o].to_numpy(float).reshape(n_trajectories, len(names) + 1)
            ee = elementary_effects(unit, moved, y)
            st = morris_statistics(ee, names, output_mean=float(np.nanmean(y)) if np.isfinite(y).any() else 0.0)
            st.insert(0, "observable", o)
            st.insert(0, "chamber_height_um", float(h))
            tables.append(st)
    table = pd.concat(tables, ignore_index=True)
    n_bad = int(runs[list(SCREEN_OBSERVABLES)].isna().all(axis=1).sum())
    return dict(table=table, runs=runs, n_runs=len(runs), n_runs_without_value=n_bad,
                ranges=ranges, n_trajectories=n_trajectories, n_levels=n_levels,
                wall_s=time.perf_counter() - t0)


def screening_markdown(res: dict, *, preset: str) -> str:
    """The screening table as markdown: per height and observable, the parameters by mu*."""
    from cellwet.outputs import markdown_table

    t = res["table"].copy()
    lines = [f"Morris screening, preset `{preset}`: {res['n_trajectories']} trajectories x "
             f"{len(res['ranges']) + 1} points x {t['chamber_height_um'].nunique()} heights = {res['n_runs']} runs "
             f"({res['n_runs_without_value']} without a value), {res['wall_s']:.0f} s.", "",
             "Ranges: " + ", ".join(f"{n} {a:g}-{b:g}" for n, (a, b) in res["ranges"].items()), ""]
    lines.append(markdown_table(t, {
        "h (um)": "{chamber_height_um:g}", "observable": "{observable}", "rank": "{rank}",
        "parameter": "{parameter}", "mu* / mean": "{mu_star_relative:.3f}", "mu (signed)": "{mu:+.3g}",
        "sigma": "{sigma:.3g}", "effects": "{n_effects}"}))
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:  # pragma: no cover - a script
    """``python3 -m cellwet.fit.screening --cache DIR [--preset draft] [--trajectories 4] [--jobs 2]``."""
    import argparse

    from cellwet.fit.forward import SweepForward

    ap = argparse.ArgumentParser(prog="python3 -m cellwet.fit.screening")
    ap.add_argument("--cache", required=True)
    ap.add_argument("--preset", default="draft")
    ap.add_argument("--trajectories", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", help="write the table here")
    a = ap.parse_args(argv)
    res = morris_screening(SweepForward(a.preset, a.cache, jobs=a.jobs), n_trajectories=a.trajectories,
                           rng=np.random.default_rng(a.seed))
    if a.csv:
        res["table"].to_csv(a.csv, index=False)
        res["runs"].to_csv(a.csv.replace(".csv", "_runs.csv"), index=False)
    print(screening_markdown(res, preset=a.preset))


if __name__ == "__main__":  # pragma: no cover
    main()
