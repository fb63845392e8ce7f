"""Pseudo-arclength continuation of the fixed points of a parametrised map.

A branch of steady states of a map ``G(x; lam)`` (a time-stepper over a period, realigned by a
phase condition: :mod:`cellwet.sim.newton`) is the curve of zeros of

    F(x, lam) = G(x; lam) - x.

Natural continuation in ``lam`` fails where the branch turns (a fold, where dF/dx is singular and
lam has a maximum along the curve). Keller's pseudo-arclength continuation parametrises the curve by
its arclength s instead: from two points y_0 = (x_0, lam_0), y_1 on the branch, the secant
tangent ``t = (y_1 - y_0) / ||y_1 - y_0||`` predicts ``y_p = y_1 + ds t``, and Newton corrects
on the bordered system

    F(x, lam) = 0,    <t, y - y_p> = 0,

whose Jacobian ``[[J_x - I, G_lam], [t_x^T W, t_lam / lam_scale^2]]`` stays regular through a fold.
The inner product is ``<a, b> = a_x . b_x / n + a_lam b_lam / lam_scale^2`` (n: the size of x), so
that an RMS change of 1 in x and a change of ``lam_scale`` in lam weigh alike.

Each Newton step solves the bordered system by GMRES on Jacobian-vector products
``(G(x + e v; lam + e mu) - G(x; lam)) / e`` (no matrix is formed; one map evaluation each) with a
backtracking line search on the residual. The step length adapts: halved where the corrector fails,
grown by 1.5 (to ``ds_max``) where it converges in at most two Newton steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cellwet import CellwetError
from cellwet.sim.krylov import gmres
from cellwet.sim.linesearch import backtrack

# (x, lam) -> (G(x; lam), v): the map at a parameter and the speed it measured
ParamMap = Callable[[np.ndarray, float], tuple[np.ndarray, float]]


@dataclass
class BranchPoint:
    """A converged point of a branch: state ``x``, parameter ``lam``, the map's speed, the residual
    ``||F||_inf`` and the corrector's cost."""

    x: np.ndarray
    lam: float
    speed: float
    residual: float
    newton_iterations: int
    map_evaluations: int


@dataclass
class Branch:
    """The points of a branch in the order found, and why the continuation stopped."""

    points: list[BranchPoint] = field(default_factory=list)
    stopped: str = ""
    map_evaluations: int = 0


class _CountedParam:
    def __init__(self, advance: ParamMap):
        self.advance = advance
        self.calls = 0

    def __call__(self, x, lam):
        self.calls += 1
        return self.advance(x, lam)


def _weighted(dx: np.ndarray, dlam: float, *, n: int, lam_scale: float) -> float:
    return float(np.sqrt(np.dot(dx, dx) / n + (dlam / lam_scale) ** 2))


def correct(advance: ParamMap, x_pred: np.ndarray, lam_pred: float, tangent: tuple[np.ndarray, float], *,
            lam_scale: float, residual_tol: float, max_newton: int = 8, forcing: float = 1e-2,
            gmres_restart: int = 30, gmres_max_restarts: int = 1, fd_rel_step: float = 1e-6
            ) -> tuple[BranchPoint | None, str]:
    """Newton-Krylov on the bordered system (module docstring) from the prediction ``(x_pred,
    lam_pred)`` with the tangent ``(t_x, t_lam)``. Returns the converged point (or None) and a message.
    Converged: ``||F||_inf <= residual_tol`` (the arclength equation is linear and holds to GMRES's
    tolerance after each step)."""
    g = _CountedParam(advance)
    n = x_pred.size
    tx, tl = np.asarray(tangent[0], dtype=float), float(tangent[1])
    x, lam = np.array(x_pred, dtype=float), float(lam_pred)

    def residual(x, lam):
        gx, v = g(x, lam)
        f = gx - x
        arc = float(np.dot(tx, x - x_pred) / n + tl * (lam - lam_pred) / lam_scale ** 2)
        return gx, v, f, arc

    gx, v, f, arc = residual(x, lam)
    if not np.isfinite(f).all():
        return None, "the map gave a non-finite state at the prediction"
    merit = float(np.sqrt(np.dot(f, f) + (n * arc) ** 2))
    for k in range(1, max_newton + 1):
        xn = max(1.0, float(np.linalg.norm(x)))

        def matvec(w, x=x, lam=lam, gx=gx):
            w = np.asarray(w, dtype=float).ravel()
            wx, wl = w[:n], float(w[n])
            wn = float(np.sqrt(np.dot(wx, wx) + (wl / lam_scale) ** 2 * n))
            if wn == 0.0:
                return np.zeros(n + 1)
            e = fd_rel_step * xn / wn
            jw = (g(x + e * wx, lam + e * wl)[0] - gx) / e - wx
            # the arclength row scaled by n, so that it weighs like one row of F
            return np.concatenate([jw, [float(np.dot(tx, wx) + n * tl * wl / lam_scale ** 2)]])

        rhs = -np.concatenate([f, [n * arc]])
        dy = gmres(matvec, rhs, rtol=forcing, restart=gmres_restart, max_restarts=gmres_max_restarts).x
        def trial(step, x=x, lam=lam, dy=dy):
            xt, lt = x + step * dy[:n], lam + step * float(dy[n])
            gt, vt, ft, at = residual(xt, lt)
            return float(np.sqrt(np.dot(ft, ft) + (n * at) ** 2)), (xt, lt, gt, vt, ft, at)

        taken = backtrack(trial, merit)
        if taken is None:
            return None, f"no Newton step lowered the residual at step {k} (||F||_inf {np.abs(f).max():.2e})"
        (x, lam, gx, v, f, arc), merit = taken
        r = float(np.abs(f).max())
        if r <= residual_tol:
            return BranchPoint(x, lam, float(v), r, k, g.calls), f"converged after {k} Newton steps"
    return None, f"not converged after {max_newton} Newton steps (||F||_inf {np.abs(f).max():.2e})"


def continue_branch(advance: ParamMap, first: BranchPoint, second: BranchPoint, *, ds: float,
                    steps: int, lam_bounds: tuple[float, float], lam_scale: float = 1.0,
                    residual_tol: float = 1e-5, ds_min: float | None = None, ds_max: float | None = None,
                    stop: Callable[[BranchPoint, BranchPoint], str | None] | None = None,
                    on_point: Callable[[BranchPoint], None] | None = None, **newton) -> Branch:
    """Follow the branch through ``first`` and ``second`` (two converged points, the direction from
    the first to the second) for at most ``steps`` further points of arclength ``ds`` (in the
    weighted norm of the module docstring; adapted between ``ds_min``, default ds/16, and
    ``ds_max``, default 4 ds). Stops where lam leaves ``lam_bounds``, where ``stop(previous, new)``
    returns a reason, or where the corrector fails at ``ds_min``. ``on_point`` sees each new point.
    ``newton``: options of :func:`correct`."""
    if ds <= 0 or steps < 1:
        raise CellwetError(f"continuation: ds = {ds!r}, steps = {steps!r}; expected ds > 0 and steps >= 1")
    lo, hi = lam_bounds
    ds_min = ds / 16 if ds_min is None else ds_min
    ds_max = 4 * ds if ds_max is None else ds_max
    n = first.x.size
    out = Branch([first, second])
    h = ds
    while len(out.points) < steps + 2:
        a, b = out.points[-2], out.points[-1]
        dx, dl = b.x - a.x, b.lam - a.lam
        norm = _weighted(dx, dl, n=n, lam_scale=lam_scale)
        if norm == 0.0:
            out.stopped = "the last two points coincide"
            return out
        tangent = (dx / norm, dl / norm)
        point, message = correct(advance, b.x + h * tangent[0], b.lam + h * tangent[1], tangent,
                                 lam_scale=lam_scale, residual_tol=residual_tol, **newton)
        if point is None:
            if h / 2 < ds_min:
                out.stopped = f"the corrector failed at ds = {h:.3g} ({message})"
                return out
            h /= 2
            continue
        out.map_evaluations += point.map_evaluations
        out.points.append(point)
        if on_point is not None:
            on_point(point)
        if not lo <= point.lam <= hi:
            out.stopped = f"lam = {point.lam:.4g} left [{lo:g}, {hi:g}]"
            return out
        reason = stop(b, point) if stop is not None else None
        if reason:
            out.stopped = reason
            return out
        if point.newton_iterations <= 2:
            h = min(1.5 * h, ds_max)
    out.stopped = f"{steps} steps taken"
    return out
