"""Stability of a steady state: the leading eigenvalues of the linearised step map.

At a fixed point x* of a period map G over a time T (:mod:`cellwet.sim.newton`: the time-stepper
over T, moved back by the phase condition), a small perturbation evolves as
``dx_{n+1} = J dx_n`` with ``J = dG/dx (x*)``. Its eigenvalues mu are the Floquet multipliers
over T; a mode grows or decays at the rate

    sigma = ln|mu| / T   (1/s),

so the state is linearly stable when every sigma < 0. The eigenvalues of largest modulus are found by
Arnoldi (``scipy.sparse.linalg.eigs``, ARPACK) on the Jacobian-vector products of
:func:`cellwet.sim.newton.jacobian_operator` (finite differences of the map; no matrix is formed).
A phase condition with a fixed reference (``ModelMap.phase_ref_um``) removes the neutral
translation mode (mu = 1 along phi_x becomes mu = 0); one that puts the centre of mass back where the
input had it (``phase_ref_um = None``) keeps it at mu = 1.
The velocity of a carried-velocity map (``phi_only = False``) adds its own slow modes (multipliers just below 1,
where phi = 0: the Stokes warm start's): leave it out of the state (``phi_only``) for Arnoldi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import ArpackNoConvergence, eigs

from cellwet import CellwetError
from cellwet.sim.newton import PeriodMap, _Counted, jacobian_operator


@dataclass
class Spectrum:
    """The leading multipliers ``mu`` (largest modulus first), their growth rates
    ``growth_rate_per_s = ln|mu| / period_s``, the eigenvectors (columns) and the cost."""

    mu: np.ndarray
    growth_rate_per_s: np.ndarray
    vectors: np.ndarray
    period_s: float
    map_evaluations: int


def growth_rates(mu: np.ndarray, *, period_s: float) -> np.ndarray:
    """sigma = ln|mu| / T in 1/s (-inf for mu = 0)."""
    with np.errstate(divide="ignore"):
        return np.log(np.abs(np.asarray(mu))) / period_s


def leading_eigenvalues(advance: PeriodMap, x_star: np.ndarray, *, period_s: float, count: int = 6,
                        fd_rel_step: float = 1e-6, tol: float = 1e-6, max_iter: int | None = None,
                        krylov_dim: int | None = None, seed: int = 0) -> Spectrum:
    """The ``count`` eigenvalues of largest modulus of J = dG/dx at ``x_star`` (module docstring),
    by ARPACK with ``krylov_dim`` Arnoldi vectors (default ``max(2 count + 1, 20)``) to relative
    accuracy ``tol``, started from a seeded random vector. ``period_s``: T of the map."""
    x = np.asarray(x_star, dtype=float).ravel()
    n = x.size
    if not 0 < count < n - 1:
        raise CellwetError(f"stability: count = {count}, expected 0 < count < {n - 1} (the state's size less 1)")
    counted = _Counted(advance)
    gx, _v = counted(x)
    op = jacobian_operator(counted, x, gx, fd_rel_step=fd_rel_step)
    ncv = min(n - 1, krylov_dim or max(2 * count + 1, 20))
    v0 = np.random.default_rng(seed).standard_normal(n)
    try:
        mu, vec = eigs(op, k=count, which="LM", tol=tol, v0=v0, ncv=ncv, maxiter=max_iter)
    except ArpackNoConvergence as exc:
        raise CellwetError(f"stability: Arnoldi did not converge ({len(exc.eigenvalues)} of {count} "
                           "eigenvalues); raise max_iter or krylov_dim, or ask for fewer") from None
    order = np.argsort(-np.abs(mu))
    mu, vec = mu[order], vec[:, order]
    return Spectrum(mu, growth_rates(mu, period_s=period_s), vec, float(period_s), counted.calls)
