"""A preconditioner for Newton-Krylov on a step map, remembered from its earlier Krylov solves.

The Newton step of a fixed-point problem ``x = G(x)`` solves ``K dx = r`` with ``K = I - J`` and
``J = dG/dx`` (:mod:`cellwet.sim.newton`). For a time-stepper over a period T most of J's
spectrum is damped away (``|mu| << 1``), so K is the identity but for the few slow modes, and
GMRES spends its iterations (one map evaluation each) on finding those modes. They hardly change
from one Newton step to the next, nor from one point of a branch to its neighbour; unpreconditioned
GMRES finds them again every time.

Every Jacobian-vector product GMRES makes is a pair ``(s, y = K s)``. With the pairs of the
earlier solves as the columns of S and Y, orthonormalised (the SVD ``S = U Sigma V^T``, kept where
``sigma > rank_tol sigma_max``; ``Q = U``, ``Z = Y V Sigma^{-1}``, so ``Z = K Q`` to the pairs'
accuracy), the preconditioner is the operator that acts as K on the span of Q and as the identity
on its complement,

    P = I + (Z - Q) Q^T,      P^{-1} = I - (Z - Q) (Q^T Z)^{-1} Q^T      (Woodbury),

and GMRES solves ``K P^{-1} w = r``, ``dx = P^{-1} w`` (right preconditioning: GMRES's residual
is K's). Where J has not changed since the pairs were made, ``K P^{-1}`` is the identity on the span
of the remembered modes and GMRES needs only the iterations for what is new. The preconditioner is
fixed while one linear solve runs (:meth:`SecantPreconditioner.freeze` before it); the pairs
that solve makes serve the next one. Only the ``memory`` most recent pairs are kept, so the pairs of
a Jacobian far from the current one age out. This is the multi-secant (Broyden-like) update of the
identity, used as a preconditioner rather than as the Jacobian, so that the Newton step stays an
inexact Newton step of the true Jacobian and keeps its convergence.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg import lu_factor, lu_solve


class SecantPreconditioner:
    """``P^{-1}`` from the last ``memory`` pairs ``(s, K s)`` (module docstring); ``memory = 0``:
    the identity (no preconditioner). ``record`` adds a pair (a pair of another size than those kept
    drops them: another problem's); ``freeze`` builds the operator from the pairs so far;
    ``solve(r)`` applies the frozen ``P^{-1}`` (the identity before any freeze, and for a vector of
    another size than the frozen pairs')."""

    def __init__(self, memory: int = 40, *, rank_tol: float = 1e-8):
        if int(memory) != memory or memory < 0:
            raise ValueError(f"SecantPreconditioner: memory = {memory!r}; expected a whole number >= 0")
        self.memory = int(memory)
        self.rank_tol = float(rank_tol)
        self._pairs: deque = deque(maxlen=max(self.memory, 1))
        self._q = self._zq = self._lu = None
        self.rank = 0

    def record(self, s: np.ndarray, ks: np.ndarray) -> None:
        """Remember one pair (``ks = K s``); copies are kept. Non-finite pairs are dropped."""
        if self.memory == 0:
            return
        s = np.array(s, dtype=float).ravel()
        ks = np.array(ks, dtype=float).ravel()
        if s.size != ks.size:
            raise ValueError(f"SecantPreconditioner.record: s has {s.size} entries, K s {ks.size}")
        if self._pairs and self._pairs[0][0].size != s.size:
            self._pairs.clear()  # another problem's pairs (another grid or unknowns): start afresh
        if np.isfinite(s).all() and np.isfinite(ks).all() and np.any(s):
            self._pairs.append((s, ks))

    def freeze(self) -> int:
        """Build ``P^{-1}`` from the pairs so far; returns its rank (0: the identity)."""
        self._q = self._zq = self._lu = None
        self.rank = 0
        if not self._pairs:
            return 0
        s = np.stack([p[0] for p in self._pairs], axis=1)
        y = np.stack([p[1] for p in self._pairs], axis=1)
        u, sig, vt = np.linalg.svd(s, full_matrices=False)
        keep = sig > self.rank_tol * sig[0]
        q = u[:, keep]
        zq = y @ (vt[keep].T / sig[keep])
        c = q.T @ zq
        # a remembered K that is singular on its own span (a fold) would blow up P^{-1}: stay the identity
        if not np.isfinite(c).all() or np.linalg.cond(c) > 1e10:
            return 0
        self._q, self._zq, self._lu = q, zq - q, lu_factor(c)
        self.rank = int(q.shape[1])
        return self.rank

    def solve(self, r: np.ndarray) -> np.ndarray:
        """``P^{-1} r`` (a new array)."""
        r = np.array(r, dtype=float).ravel()
        if self._q is None or self._q.shape[0] != r.size:
            return r
        return r - self._zq @ lu_solve(self._lu, self._q.T @ r)
