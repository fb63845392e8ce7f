"""The paper's simulation figures as sweeps, tables, plots and checked claims.

Each figure lists its runs (:class:`~cellwet.sim.sweep.RunSpec`), turns their summaries into a
table, draws it, and evaluates the paper's claims (docs/paper-figures.md) from the table with a stated
test. "Within scatter" uses each run's measured scatter: the difference between the mean speeds
of the two halves of its final averaging window (``speed_scatter_um_per_s``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.sim.observables import young_cap
from cellwet.sim.sweep import RunSpec, spec

A_SWEEP = (10.0, 20.0, 30.0, 40.0)
H_SWEEP = (4.0, 6.0, 8.0, 10.0)
# The one-substrate runs whose claims compare speeds within each run's scatter (Figs. 2, 4b, S2)
# get four times the scene's 300 s: at A = 30 pN the `standard` cell settles into a limit cycle of
# period ~32 s only after ~305 s, and without damping (Fig. S2) after 770 s (`cellwet reproduce s2`
# with this limit); a claim on a run stopped before it compares half-periods. The
# runs that settle earlier stop where they did. Fig. 4a's 25-point map keeps the scene's limit (its
# claims are a 10x ratio and where the maximum lies; its 12 unsettled points would add about
# 40 min of CPU to `reproduce fig4` at four times the time).
TREND_MAX_TIME_S = 1200.0


# claim tests ---------------------------------------------------------------------------------
def monotonic(values, scatter, *, increasing: bool) -> tuple[bool, str]:
    """Holds when no step goes the wrong way by more than the two runs' scatter and the whole
    change exceeds the end points' scatter."""
    v = np.asarray(values, float)
    s = np.asarray(scatter, float)
    if len(v) < 2 or not np.isfinite(v).all():
        return False, "missing or failed runs"
    d = np.diff(v) * (1 if increasing else -1)
    tol = s[1:] + s[:-1]
    wrong = d < -tol
    total = (v[-1] - v[0]) * (1 if increasing else -1)
    ok = (not wrong.any()) and total > s[0] + s[-1]
    word = "rise" if increasing else "fall"
    return bool(ok), (f"values {np.round(v, 5).tolist()}; steps {np.round(d, 5).tolist()} against "
                      f"scatter {np.round(tol, 5).tolist()}; overall {word} {total:.4g}")


def extremum_at(x, values, target, *, kind: str) -> tuple[bool, str]:
    v = np.asarray(values, float)
    if not np.isfinite(v).all():
        return False, "missing or failed runs"
    i = int(np.argmax(v) if kind == "max" else np.argmin(v))
    return bool(np.isclose(x[i], target)), f"{kind} {v[i]:.4g} at {x[i]:g} (claimed at {target:g}); values {np.round(v, 5).tolist()}"


def interior_max(x, values) -> tuple[bool, str]:
    v = np.asarray(values, float)
    if not np.isfinite(v).all():
        return False, "missing or failed runs"
    i = int(np.argmax(v))
    return bool(0 < i < len(v) - 1), f"max {v[i]:.4g} at {x[i]:g}; values {np.round(v, 5).tolist()}"


def nearly_constant(values, rel: float) -> tuple[bool, str]:
    v = np.asarray(values, float)
    if not np.isfinite(v).all():
        return False, "missing or failed runs"
    spread = (v.max() - v.min()) / abs(v.mean())
    return bool(spread < rel), f"relative spread {spread:.3f} (threshold {rel:g}); values {np.round(v, 5).tolist()}"


def claim(cid: str, text: str, result: tuple[bool, str], runs: pd.DataFrame | None = None) -> dict:
    """One claim's record; with ``runs`` (the table rows the claim rests on), an evidence that
    ends with how many of them were not steady by their time limit (their speeds are the last
    window's means, their scatter that window's halves)."""
    evidence = result[1]
    counts = {}
    if runs is not None and "steady" in runs and len(runs):
        unsteady = int((~runs["steady"].fillna(False).astype(bool)).sum())
        counts = {"runs": len(runs), "runs_not_steady": unsteady, "runs_scope": "claim"}
        if unsteady:
            evidence += f"; {unsteady} of {len(runs)} runs not steady by their time limit"
    return {"id": cid, "claim": text, "holds": bool(result[0]), "evidence": evidence, **counts}


# figures ---------------------------------------------------------------------------------------
@dataclass
class Figure:
    name: str
    title: str
    specs: Callable[[str], list[RunSpec]]
    claims: Callable[[pd.DataFrame], list[dict]]
    x: str
    series: str | None = None


def fig2_specs(p):
    return [spec("single_substrate", p, {"panel": "b", "adhesion_pN": a}, adhesion_pN=a,
                 max_time_s=TREND_MAX_TIME_S) for a in A_SWEEP]


def fig2_claims(df):
    d = df.sort_values("adhesion_pN")
    return [claim("fig2-speed-rises", "On one substrate, speed rises with adhesion A (10-40 pN) without saturating",
                  monotonic(d.speed_um_per_s, d.speed_scatter_um_per_s, increasing=True), d),
            claim("fig2-heff-falls", "H_eff falls as adhesion rises",
                  monotonic(d.effective_height_um, 0.002 * d.effective_height_um, increasing=False), d)]


def fig3_specs(p):
    ab = [spec("chamber", p, {"panel": "ab", "chamber_height_um": h}, chamber_height_um=h) for h in H_SWEEP]
    cd = [spec("chamber", p, {"panel": "cd", "adhesion_pN": a}, adhesion_pN=a, chamber_height_um=6.0)
          for a in A_SWEEP]
    return ab + cd


def fig3_claims(df):
    ab = df[df.panel == "ab"].sort_values("chamber_height_um")
    cd = df[df.panel == "cd"].sort_values("adhesion_pN")
    return [claim("fig3ab-speed", "In a chamber (30/30 pN), lower height gives higher speed",
                  monotonic(ab.speed_um_per_s, ab.speed_scatter_um_per_s, increasing=False), ab),
            claim("fig3ab-heff", "Lower chamber height gives lower H_eff",
                  monotonic(ab.effective_height_um, 0.002 * ab.effective_height_um, increasing=True), ab),
            claim("fig3cd-heff-peak", "h = 6 um, top 30 pN: H_eff peaks at bottom adhesion = top",
                  extremum_at(cd.adhesion_pN.to_numpy(), cd.effective_height_um, 30.0, kind="max"), cd),
            claim("fig3cd-speed-min", "h = 6 um, top 30 pN: speed is lowest at bottom adhesion = top",
                  extremum_at(cd.adhesion_pN.to_numpy(), cd.speed_um_per_s, 30.0, kind="min"), cd)]


def map_axes(points: int) -> tuple[tuple, tuple]:
    """Fig. 4a's axes with ``points`` values each: adhesion 10-40 pN evenly, substrate friction
    1-1000 Pa s/um evenly in log (both ends kept, so the claims' corners are the same)."""
    if int(points) != points or points < 2:
        raise CellwetError(f"map points = {points!r}: expected a whole number >= 2")
    a = tuple(float(v) for v in np.round(np.linspace(10.0, 40.0, int(points)), 3))
    xi = tuple(float(v) for v in np.round(np.logspace(0, 3, int(points)), 3))
    return a, xi


A_MAP, XI_MAP = map_axes(5)


def fig4a_map_specs(p, points: int = 5):
    """Fig. 4a's map: one one-substrate run per (adhesion, friction), ``points`` x ``points``."""
    a_axis, xi_axis = map_axes(points)
    return [spec("single_substrate", p, {"panel": "a", "adhesion_pN": A, "friction_Pa_s_per_um": xi},
                 adhesion_pN=A, friction_Pa_s_per_um=xi) for A in a_axis for xi in xi_axis]


def fig4_specs(p):
    a = fig4a_map_specs(p)
    b = [spec("single_substrate", p, {"panel": "b", "friction_law": law, "adhesion_pN": A},
              adhesion_pN=A, friction_law=law, max_time_s=TREND_MAX_TIME_S)
         for law in ("linear", "exponential") for A in A_SWEEP]
    c = [spec("chamber", p, {"panel": "c", "friction_law": law, "adhesion_pN": A},
              adhesion_pN=A, friction_law=law, chamber_height_um=6.0) for law in ("linear", "exponential")
         for A in A_SWEEP]
    return a + b + c


def fig4_claims(df):
    a = df[df.panel == "a"]
    out = []
    if len(a):
        vmax = a.speed_um_per_s.max()
        stall = a[(a.adhesion_pN == A_MAP[0]) & (a.friction_Pa_s_per_um == XI_MAP[-1])].speed_um_per_s
        best = a.loc[a.speed_um_per_s.idxmax()]
        out.append(claim("fig4a-stall", "Cells stall at low adhesion and high friction (A = 10 pN, xi = 1000: "
                         "speed below 10% of the map's maximum)",
                         (bool(len(stall) and stall.iloc[0] < 0.1 * vmax),
                          f"speed {float(stall.iloc[0]) if len(stall) else float('nan'):.4g} vs max {vmax:.4g}"), a))
        out.append(claim("fig4a-max", "The highest speed is at large adhesion and low friction (A >= 30 pN, "
                         "xi <= 31.6)", (bool(best.adhesion_pN >= 30 and best.friction_Pa_s_per_um <= 31.7),
                                          f"max at A = {best.adhesion_pN:g}, xi = {best.friction_Pa_s_per_um:g}"), a))
    for law, panel, cid, text, fn in (
            ("linear", "b", "fig4b-linear", "Linear friction-adhesion: unconfined speed keeps rising with A",
             lambda d: monotonic(d.speed_um_per_s, d.speed_scatter_um_per_s, increasing=True)),
            ("exponential", "b", "fig4b-exp", "Exponential friction-adhesion: unconfined speed is biphasic",
             lambda d: interior_max(d.adhesion_pN.to_numpy(), d.speed_um_per_s)),
            ("exponential", "c", "fig4c-exp", "Exponential friction, confined (h = 6, top 30): speed falls with "
             "bottom adhesion", lambda d: monotonic(d.speed_um_per_s, d.speed_scatter_um_per_s, increasing=False)),
            ("linear", "c", "fig4c-linear", "Linear friction, confined: speed lowest at equal adhesion (30 pN)",
             lambda d: extremum_at(d.adhesion_pN.to_numpy(), d.speed_um_per_s, 30.0, kind="min"))):
        d = df[(df.panel == panel) & (df.friction_law == law)].sort_values("adhesion_pN")
        if len(d):
            out.append(claim(cid, text, fn(d), d))
    return out


def s2_specs(p):
    return [spec("single_substrate", p, {"damping_Pa_s_per_um": xd, "adhesion_pN": a},
                 adhesion_pN=a, damping_Pa_s_per_um=xd, max_time_s=TREND_MAX_TIME_S)
            for a in (10.0, 30.0) for xd in (0.0, 0.05, 0.5)]


def s2_claims(df):
    # the paper says "changes little" and gives no number: the 10% criterion is ours
    return [claim(f"s2-damping-A{a:g}", f"Speed changes little for xi_d = 0-0.5 Pa s/um (A = {a:g} pN; "
                  "criterion, ours: relative spread < 10%)",
                  nearly_constant(df[df.adhesion_pN == a].speed_um_per_s, 0.10), df[df.adhesion_pN == a])
            for a in (10.0, 30.0)]


def s3_specs(p):
    return [spec("static_wetting", p, {"adhesion_pN": a}, adhesion_pN=a) for a in (10.0, 20.0)]


def s3_claims(df):
    out = []
    for _, r in df.iterrows():
        y = young_cap(120.0, r.adhesion_pN, 20.0)["contact_angle_deg"]
        out.append(claim(f"s3-A{r.adhesion_pN:g}", f"Static shape agrees with the energy minimum (Young's angle "
                         f"{y:.0f} deg within 5 deg) at A = {r.adhesion_pN:g} pN",
                         (bool(abs(r.contact_angle_deg - y) < 5), f"angle {r.contact_angle_deg:.2f} deg")))
    return out


def s4_specs(p):
    return [spec("single_substrate", p, {"case": "single"}, adhesion_pN=20.0),
            spec("chamber", p, {"case": "symmetric"}, chamber_height_um=6.0),
            spec("chamber", p, {"case": "asymmetric"}, chamber_height_um=6.0, adhesion_pN=10.0)]


def s4_claims(df):
    return [claim(f"s4-retrograde-{r.case}", f"Retrograde flow in the cell frame ({r.case})",
                  (bool(r.mean_flow_in_cell_frame_um_per_s < 0),
                   f"phi-weighted mean u_x - v = {r.mean_flow_in_cell_frame_um_per_s:.4g} um/s"))
            for _, r in df.iterrows()]


def s6_specs(p):
    return [spec("chamber", p, {"chamber_height_um": h}, chamber_height_um=h) for h in (4.0, 6.0)]


def s6_claims(df):
    d = df.sort_values("chamber_height_um")
    sh = d.shear_variation.to_numpy()
    return [claim("s6-shear", "Vertical shear (variation of (1/L) int |phi u_x| dx across the cell, lab "
                  "frame as in the caption) grows with chamber height (4 -> 6 um)", (bool(sh[-1] > sh[0]), f"variation {np.round(sh, 4).tolist()}"))]


def s7_specs(p):
    return [spec("chamber", p, {"chamber_height_um": h}, chamber_height_um=h, protrusion_mode="band_fraction",
                 band_fraction=0.5) for h in H_SWEEP]


def s7_claims(df):
    return [claim("s7-constant", "lambda/h = 0.5: speed independent of chamber height (spread < 15%)",
                  nearly_constant(df.sort_values("chamber_height_um").speed_um_per_s, 0.15), df)]


def s8_specs(p):
    return [spec("chamber", p, {"chamber_height_um": h}, chamber_height_um=h, protrusion_mode="whole_front")
            for h in H_SWEEP]


def s8_claims(df):
    return [claim("s8-constant", "Active stress over the whole front: speed nearly independent of height "
                  "(spread < 15%)", nearly_constant(df.sort_values("chamber_height_um").speed_um_per_s, 0.15), df)]


def s12_specs(p):
    return [spec("single_substrate", p, {"period_s": T, "adhesion_pN": a}, adhesion_pN=a,
                 oscillation_period_s=T) for T in (20.0, 40.0) for a in A_SWEEP]


def s12_claims(df):
    out = []
    for T in (20.0, 40.0):
        d = df[df.period_s == T].sort_values("adhesion_pN")
        out.append(claim(f"s12-speed-T{T:g}", f"Oscillating stress (T = {T:g} s): mean speed rises with adhesion",
                         monotonic(d.speed_um_per_s, d.speed_scatter_um_per_s, increasing=True), d))
        out.append(claim(f"s12-heff-T{T:g}", f"Oscillating stress (T = {T:g} s): H_eff falls with adhesion",
                         monotonic(d.effective_height_um, 0.01 * d.effective_height_um, increasing=False), d))
    return out


FIGURES: dict[str, Figure] = {f.name: f for f in [
    Figure("fig2", "Fig. 2b: one substrate", fig2_specs, fig2_claims, "adhesion_pN"),
    Figure("fig3", "Fig. 3: chamber height (a,b) and bottom adhesion (c,d)", fig3_specs, fig3_claims, "chamber_height_um", "panel"),
    Figure("fig4", "Fig. 4: friction and adhesion", fig4_specs, fig4_claims, "adhesion_pN", "panel"),
    Figure("s2", "Fig. S2: damping", s2_specs, s2_claims, "damping_Pa_s_per_um", "adhesion_pN"),
    Figure("s3", "Fig. S3: static shapes", s3_specs, s3_claims, "adhesion_pN"),
    Figure("s4", "Fig. S4: flow fields", s4_specs, s4_claims, "case"),
    Figure("s6", "Fig. S6: vertical flow profile", s6_specs, s6_claims, "chamber_height_um"),
    Figure("s7", "Fig. S7: band width = h/2", s7_specs, s7_claims, "chamber_height_um"),
    Figure("s8", "Fig. S8: stress over the whole front", s8_specs, s8_claims, "chamber_height_um"),
    Figure("s12", "Fig. S12: oscillating protrusion", s12_specs, s12_claims, "adhesion_pN", "period_s"),
]}
