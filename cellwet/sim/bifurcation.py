"""Where a branch of steady states changes stability: detection and location of bifurcations.

A steady state x*(lam) of a period map ``G(x; lam)`` (:mod:`cellwet.sim.newton`) is stable while every
multiplier mu of ``J = dG/dx`` lies inside the unit circle. Along a branch it loses (or gains)
stability where a multiplier crosses it, and how it crosses names the bifurcation of the flow whose
time-T map G is:

- a real multiplier through +1: a **fold** (the branch turns: lam has an extremum along the arclength)
  or a **branch point** (another branch crosses it; on a mirror-symmetric branch whose crossing mode is
  odd, a symmetry-breaking **pitchfork**);
- a real multiplier through -1: a **period doubling** (of a map with a forcing of period T, such as the
  face sweep; the time-T map of an autonomous flow has no negative multiplier);
- a complex pair through ``|mu| = 1``: a **Hopf** bifurcation (a limit cycle is born; for a forced map
  a Neimark-Sacker, a torus), with the cycle's period near ``2 pi T / |arg mu|``.

With the growth rate ``sigma = ln|mu| / T`` (1/s) of the crossing multiplier as the test function, each is
a simple zero of sigma(lam), bracketed by two points of opposite sign. :func:`locate_crossing` narrows the
bracket by the Illinois variant of regula falsi (superlinear on a smooth sigma, never leaves the bracket);
:func:`fold_on_branch` locates a fold from three points of an arclength branch around the extremum of lam
by the parabola through them (the fold is where ``dlam/ds = 0``; sigma is not a test function there on a
branch parametrised by lam, since the branch does not exist beyond it).

The functions are pure: they call what they are given (a test function, the branch's points) and keep no
state; the chamber's use is :mod:`cellwet.paper.branches`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from cellwet import CellwetError

#: the kinds a crossing can be (module docstring)
KINDS = ("fold or branch point", "pitchfork", "period doubling", "hopf")
#: a located bracket whose two sigmas are both at least this fraction of the first bracket's larger one
#: is a jump of the test function, not a smooth zero (:attr:`Crossing.jump`)
JUMP_FRACTION = 0.25


def crossing_kind(mu: complex, *, odd: bool | None = None, imag_rel_tol: float = 1e-6) -> str:
    """The kind of bifurcation (:data:`KINDS`) at which the multiplier ``mu`` crosses the unit circle:
    ``hopf`` for a complex one, ``period doubling`` for a negative real one, else ``pitchfork`` where
    its mode is odd on a mirror-symmetric branch (``odd=True``) and ``fold or branch point`` otherwise."""
    mu = complex(mu)
    if abs(mu.imag) > imag_rel_tol * max(abs(mu), 1e-300):
        return "hopf"
    if mu.real < 0:
        return "period doubling"
    return "pitchfork" if odd else "fold or branch point"


@dataclass
class Crossing:
    """A zero of the test function sigma(lam) located within ``[lam_low, lam_high]``: the estimate
    ``lam`` (the last secant through the bracket), sigma at the bracket's ends, every evaluation made
    (``history``: (lam, sigma) in order) and why the search ended."""

    lam: float
    lam_low: float
    lam_high: float
    sigma_low: float
    sigma_high: float
    evaluations: int
    converged: bool
    message: str
    history: list[tuple[float, float]] = field(default_factory=list)
    sigma_first_low: float = math.nan  # sigma at the first bracket's ends
    sigma_first_high: float = math.nan

    @property
    def width(self) -> float:
        return self.lam_high - self.lam_low

    @property
    def jump(self) -> bool:
        """True where sigma stays large on both sides of the final bracket (at least
        :data:`JUMP_FRACTION` of the larger end value of the first bracket): a jump of the test
        function across it (another state, or a mode that takes over), not a smooth simple zero."""
        first = max(abs(self.sigma_first_low), abs(self.sigma_first_high))
        return bool(min(abs(self.sigma_low), abs(self.sigma_high)) >= JUMP_FRACTION * first)


def locate_crossing(sigma: Callable[[float], float], lam_a: float, lam_b: float, *, sigma_a: float | None = None,
                    sigma_b: float | None = None, lam_tol: float, max_evaluations: int = 12) -> Crossing:
    """The zero of ``sigma`` between ``lam_a`` and ``lam_b`` (of opposite signs there) by the Illinois
    method: each new point is the secant root through the bracket's ends,

        lam_new = lam_lo - sigma_lo (lam_hi - lam_lo) / (sigma_hi - sigma_lo),

    the end on the side that kept its sign twice having its sigma halved (so that a convex sigma does not
    move one end only). Stops when the bracket is narrower than ``lam_tol`` or the secant root moved by less
    than ``lam_tol / 2``, or after ``max_evaluations`` new evaluations (``converged`` False, the bracket as far
    as it got). ``sigma`` may raise :class:`cellwet.CellwetError` (no state there): the search then ends with
    what it has, saying so. ``sigma_a`` / ``sigma_b``, where known, save the ends' evaluations."""
    if not (lam_tol > 0 and math.isfinite(lam_tol)):
        raise CellwetError(f"locate_crossing: lam_tol = {lam_tol!r}; expected a positive finite number")
    history: list[tuple[float, float]] = []

    def f(lam: float) -> float:
        s = float(sigma(float(lam)))
        history.append((float(lam), s))
        if not math.isfinite(s):
            raise CellwetError(f"the test function is {s} at {lam:g}")
        return s

    sa = f(lam_a) if sigma_a is None else float(sigma_a)
    sb = f(lam_b) if sigma_b is None else float(sigma_b)
    lo, hi, slo, shi = (lam_a, lam_b, sa, sb) if lam_a <= lam_b else (lam_b, lam_a, sb, sa)
    if not (np.sign(slo) * np.sign(shi) < 0):
        raise CellwetError(f"locate_crossing: the test function has the same sign at {lo:g} ({slo:+.3g}) and "
                           f"{hi:g} ({shi:+.3g}); expected a bracket of a zero")
    n0 = len(history)
    guess, side, flo, fhi = math.nan, 0, slo, shi  # flo/fhi: the (possibly halved) values the secant uses
    first = (slo, shi)

    def done(lam, lo, hi, slo, shi, converged, message):
        c = Crossing(lam, lo, hi, slo, shi, len(history) - n0, converged, message, history, *first)
        if converged and c.jump:
            c.message += (f"; sigma is {slo:+.3g} and {shi:+.3g} across it: a jump of the test function, "
                          "not a smooth zero")
        return c

    while True:
        if hi - lo < lam_tol:
            return done(_secant(lo, hi, flo, fhi), lo, hi, slo, shi, True, f"bracket narrower than {lam_tol:g}")
        if len(history) - n0 >= max_evaluations:
            return done(_secant(lo, hi, flo, fhi), lo, hi, slo, shi, False,
                        f"{max_evaluations} evaluations, bracket still {hi - lo:.3g} wide")
        new = _secant(lo, hi, flo, fhi)
        if not lo < new < hi:  # round-off at a bracket of a few ulps
            new = 0.5 * (lo + hi)
        if math.isfinite(guess) and abs(new - guess) < 0.5 * lam_tol:
            return done(new, lo, hi, slo, shi, True, f"secant root moved less than {0.5 * lam_tol:g}")
        guess = new
        try:
            s = f(new)
        except CellwetError as exc:
            return done(new, lo, hi, slo, shi, False, f"no value at {new:g} ({exc})")
        if s == 0.0:
            return done(new, new, new, 0.0, 0.0, True, "exact zero")
        if np.sign(s) == np.sign(slo):
            lo, slo, flo = new, s, s
            fhi = fhi * 0.5 if side == -1 else fhi
            side = -1
        else:
            hi, shi, fhi = new, s, s
            flo = flo * 0.5 if side == 1 else flo
            side = 1


def _secant(lo: float, hi: float, slo: float, shi: float) -> float:
    return lo - slo * (hi - lo) / (shi - slo) if shi != slo else 0.5 * (lo + hi)


def fold_on_branch(lam: Sequence[float], coordinate: Sequence[float]) -> tuple[float, float, int] | None:
    """A fold of a branch given as its points in arclength order: ``lam`` and a coordinate that is
    monotonic along the branch through the fold (a norm or a point value of x, the speed where it turns
    smoothly). Where lam has an interior extremum (at index k), the parabola lam(c) through points
    k-1, k, k+1 gives the fold ``lam_f = lam(c_f)``, ``dlam/dc (c_f) = 0``. Returns ``(lam_f, c_f, k)``, or
    None where lam is monotonic (no fold among the points) or the three points are not a parabola's
    extremum (the coordinate not monotonic there)."""
    lam = np.asarray(lam, dtype=float)
    c = np.asarray(coordinate, dtype=float)
    if lam.shape != c.shape or lam.ndim != 1:
        raise CellwetError(f"fold_on_branch: lam {lam.shape} and coordinate {c.shape}; expected two 1D arrays alike")
    d = np.diff(lam)
    turns = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)
    if not len(turns):
        return None
    k = int(turns[0]) + 1
    cc, ll = c[k - 1:k + 2], lam[k - 1:k + 2]
    if not (np.all(np.diff(cc) > 0) or np.all(np.diff(cc) < 0)):
        return None
    a2, a1, a0 = np.polyfit(cc, ll, 2)
    if a2 == 0:
        return None
    c_f = -a1 / (2 * a2)
    return float(a0 - a1 ** 2 / (4 * a2)), float(c_f), k


def stability_changes(lam: Sequence[float], sigma: Sequence[float]) -> list[tuple[int, int]]:
    """The pairs of consecutive indices (in the order of ``lam``, sorted) between which the test function
    ``sigma`` changes sign: each brackets a crossing. NaN entries are skipped (their neighbours pair up)."""
    lam = np.asarray(lam, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    order = [int(i) for i in np.argsort(lam, kind="stable") if np.isfinite(sigma[i])]
    return [(a, b) for a, b in zip(order, order[1:]) if np.sign(sigma[a]) * np.sign(sigma[b]) < 0]
