"""GMRES that spends one operator product per iteration and no more.

Newton-Krylov on a step map (:mod:`cellwet.sim.newton`, :mod:`cellwet.sim.arclength`) pays one
map of the time-stepper, seconds to minutes, for each product ``A v``. scipy's
``scipy.sparse.linalg.gmres`` (1.17) makes one product more per restart cycle than it iterates:
at the end of each cycle it re-evaluates the true residual ``b - A x`` (and it applies the operator
to the zero vector once at its start, which a Jacobian-vector product answers without a map).
Here that residual comes from the Arnoldi relation instead, ``A V_k = V_{k+1} H_k``, so that

    r_k = b - A x_k = V_{k+1} (beta e_1 - H_k y_k),    x_k = x_0 + V_k y_k,

at no product's cost, and a restart cycle starts from it. For an operator that is linear this is
the true residual to rounding (tested against ``b - A x``), with a drift of about machine epsilon
times the condition number per cycle, which matters only far below the forcing tolerances of
Newton (1e-2); for finite-difference products it is the residual of the products as they were
made, which is what GMRES minimised.

The iteration (Saad and Schultz 1986): Arnoldi with classical Gram-Schmidt, repeated once where
the first pass lost more than half of the vector's norm (CGS2: "twice is enough"), Givens
rotations for the running value of ``min ||beta e_1 - H_k y||``, the residual norm at every step;
it stops where that is at most ``rtol ||b||``, where the Krylov space became invariant (``A v_j``
in the span of the earlier vectors; exact for a non-singular A, the least-squares residual for a
singular one), or after ``max_restarts`` cycles of ``restart`` products. At the end of each cycle
the small least-squares problem is solved afresh (``numpy.linalg.lstsq``), so a singular H_k
gives the least-squares y and an honest residual rather than an overflow.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class KrylovResult:
    """What :func:`gmres` found: ``x``; ``products``, the operator products it made;
    ``relative_residual``, ``||b - A x|| / ||b||`` by the Arnoldi relation (module docstring);
    ``converged``: that is at most ``rtol``."""

    x: np.ndarray
    products: int
    relative_residual: float
    converged: bool


def gmres(matvec: Callable[[np.ndarray], np.ndarray], b: np.ndarray, *, rtol: float, restart: int = 30,
          max_restarts: int = 1, x0: np.ndarray | None = None) -> KrylovResult:
    """Solve ``A x = b`` by restarted GMRES, ``matvec(v) = A v``, to ``||b - A x|| <= rtol ||b||``.

    At most ``restart * max_restarts`` products (one more for a non-zero ``x0``, its residual), and
    no residual check of their own (module docstring). A product that is not finite ends the solve
    with the iterate before it (``converged`` False); so does a ``b`` that is not finite, before any
    product. ``b`` and ``x0`` are not modified."""
    if restart < 1 or max_restarts < 1:
        raise ValueError(f"gmres: restart = {restart}, max_restarts = {max_restarts}; expected each >= 1")
    b = np.asarray(b, dtype=float).ravel()
    n = b.size
    bnorm = float(np.linalg.norm(b))
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float).ravel()
    products = 0
    if not np.isfinite(bnorm):
        return KrylovResult(x, 0, float("nan"), False)
    if bnorm == 0.0:
        return KrylovResult(np.zeros(n), 0, 0.0, True)
    if x0 is None or not np.any(x):
        r = b.copy()
    else:
        r = b - np.asarray(matvec(x.copy()), dtype=float).ravel()
        products += 1
    target = rtol * bnorm
    for _cycle in range(max_restarts):
        beta = float(np.linalg.norm(r))
        rel = beta / bnorm
        if beta <= target:
            return KrylovResult(x, products, rel, True)
        m = restart
        v = np.zeros((m + 1, n))
        h = np.zeros((m + 1, m))  # the Hessenberg matrix as made (the residual's relation needs it)
        cs, sn = np.zeros(m), np.zeros(m)
        g = np.zeros(m + 1)
        g[0] = beta
        v[0] = r / beta
        k = 0
        invariant = bad = False
        for j in range(m):
            w = np.asarray(matvec(v[j].copy()), dtype=float).ravel()
            products += 1
            if not np.isfinite(w).all():
                bad = True
                break
            wnorm0 = a_vj = float(np.linalg.norm(w))
            for _pass in range(2):
                c = v[: j + 1] @ w
                w = w - c @ v[: j + 1]
                h[: j + 1, j] += c
                if float(np.linalg.norm(w)) > 0.5 * wnorm0:
                    break
                wnorm0 = float(np.linalg.norm(w))
            h[j + 1, j] = float(np.linalg.norm(w))
            col = h[: j + 2, j].copy()
            for i in range(j):
                col[i], col[i + 1] = cs[i] * col[i] + sn[i] * col[i + 1], -sn[i] * col[i] + cs[i] * col[i + 1]
            den = float(np.hypot(col[j], col[j + 1]))
            cs[j], sn[j] = (1.0, 0.0) if den == 0.0 else (col[j] / den, col[j + 1] / den)
            g[j], g[j + 1] = cs[j] * g[j], -sn[j] * g[j]
            k = j + 1
            invariant = h[j + 1, j] <= 1e-14 * a_vj
            if not invariant:
                v[j + 1] = w / h[j + 1, j]
            if abs(g[k]) <= target or invariant:
                break
        if k == 0:
            return KrylovResult(x, products, rel, False)
        # the least-squares problem min ||beta e_1 - H_k y|| solved afresh (a singular H_k, as at a
        # fold, gives the least-squares y rather than an overflow of the back substitution)
        rhs = np.zeros(k + 1)
        rhs[0] = beta
        y = np.linalg.lstsq(h[: k + 1, :k], rhs, rcond=None)[0]
        if not np.isfinite(y).all():
            return KrylovResult(x, products, rel, False)
        x = x + y @ v[:k]
        e = rhs - h[: k + 1, :k] @ y
        rel = float(np.linalg.norm(e)) / bnorm
        # v_k exists unless the space became invariant, where e_k = -h_{k,k-1} y_{k-1} is rounding
        r = e @ v[: k + 1] if not invariant else e[:k] @ v[:k]
        if bad or invariant:  # an invariant space: restarting cannot lower the residual further
            return KrylovResult(x, products, rel, (not bad) and rel <= rtol)
        if rel <= rtol:
            return KrylovResult(x, products, rel, True)
    return KrylovResult(x, products, rel, rel <= rtol)
