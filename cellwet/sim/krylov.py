"""GMRES that spends one operator product per iteration and no more.

Newton-Krylov on a step map (:mod:`cellwet.sim.newton`, :mod:`cellwet.sim.arclength`) pays one
map of the time-stepper, seconds to minutes, for each product ``A v``. scipy's
``scipy.sparse.linalg.gmres`` (1.17) makes one product more per restart cycle than it iterates:
at the end of each cycle it re-evaluates the true residual ``b - A x`` (and it applies the operator
to the zero vector once at its start, which a Jacobian-vector product answers without a map). Here
that residual comes from
the Arnoldi relation instead, ``A V_k = V_{k+1} H_k``, so that

    r_k = b - A x_k = V_{k+1} (beta e_1 - H_k y_k),    x_k = x_0 + V_k y_k,

at no product's cost, and a restart cycle starts from it. For an operator that is linear this is
the true residual to rounding (tested against ``b - A x``); for finite-difference products it is
the residual of the products as they were made, which is what GMRES minimised.

The iteration (Saad and Schultz 1986): Arnoldi with modified Gram-Schmidt done twice (a second
pass where the first lost more than half of the vector's norm: "twice is enough"), Givens
rotations for the least-squares problem ``min ||beta e_1 - H_k y||``, whose value is the residual
norm at every step; it stops where that is at most ``rtol ||b||``, at a breakdown (the Krylov
space is invariant: the solve is exact), or after ``max_restarts`` cycles of ``restart`` products.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class KrylovResult:
    """What :func:`gmres` found: ``x``; ``products``, the operator products it made;
    ``relative_residual``, ``||b - A x|| / ||b||`` by the Arnoldi relation (module docstring);
    ``converged``: that is at most ``rtol`` (or the space became invariant)."""

    x: np.ndarray
    products: int
    relative_residual: float
    converged: bool


def gmres(matvec: Callable[[np.ndarray], np.ndarray], b: np.ndarray, *, rtol: float, restart: int = 30,
          max_restarts: int = 1, x0: np.ndarray | None = None) -> KrylovResult:
    """Solve ``A x = b`` by restarted GMRES, ``matvec(v) = A v``, to ``||b - A x|| <= rtol ||b||``.

    At most ``restart * max_restarts`` products and never one more (module docstring). A product
    that is not finite ends the solve with the iterate before it (``converged`` False). ``b`` and
    ``x0`` are not modified."""
    if restart < 1 or max_restarts < 1:
        raise ValueError(f"gmres: restart = {restart}, max_restarts = {max_restarts}; expected each >= 1")
    b = np.asarray(b, dtype=float).ravel()
    n = b.size
    bnorm = float(np.linalg.norm(b))
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float).ravel()
    products = 0
    if bnorm == 0.0:
        return KrylovResult(np.zeros(n), 0, 0.0, True)
    if x0 is None or not np.any(x):
        r = b.copy()
    else:
        r = b - np.asarray(matvec(x.copy()), dtype=float).ravel()
        products += 1
    target = rtol * bnorm
    rel = float(np.linalg.norm(r)) / bnorm
    for _cycle in range(max_restarts):
        beta = float(np.linalg.norm(r))
        rel = beta / bnorm
        if beta <= target:
            return KrylovResult(x, products, rel, True)
        m = restart
        v = np.zeros((m + 1, n))
        h = np.zeros((m + 1, m))  # the Hessenberg matrix as made (the residual's relation needs it)
        rot = np.zeros((m + 1, m))  # its rotated copy, upper triangular in its first k columns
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
            wnorm0 = float(np.linalg.norm(w))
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
            col[j], col[j + 1] = den, 0.0
            rot[: j + 2, j] = col
            g[j], g[j + 1] = cs[j] * g[j], -sn[j] * g[j]
            k = j + 1
            invariant = h[j + 1, j] <= 1e-14 * max(1.0, float(np.abs(h[: j + 1, j]).max()))
            if not invariant:
                v[j + 1] = w / h[j + 1, j]
            if abs(g[k]) <= target or invariant:
                break
        if k == 0:
            return KrylovResult(x, products, rel, False)
        y = _back_substitute(rot[:k, :k], g[:k])
        if not np.isfinite(y).all():
            return KrylovResult(x, products, rel, False)
        x = x + y @ v[:k]
        e = -h[: k + 1, :k] @ y
        e[0] += beta
        r = e @ v[: k + 1] if not invariant else np.zeros(n)
        rel = float(np.linalg.norm(e)) / bnorm if not invariant else 0.0
        if bad:
            return KrylovResult(x, products, rel, False)
        if rel <= rtol or invariant:
            return KrylovResult(x, products, rel, True)
    return KrylovResult(x, products, rel, rel <= rtol)


def _back_substitute(u: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``u y = g`` for upper-triangular ``u`` (a zero pivot gives a non-finite y, which the caller
    refuses)."""
    k = g.size
    y = np.zeros(k)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(k - 1, -1, -1):
            y[i] = (g[i] - u[i, i + 1:] @ y[i + 1:]) / u[i, i]
    return y
