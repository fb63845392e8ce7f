r"""The backtracking line search of the Newton solvers (:func:`cellwet.sim.newton.solve_fixed_point`,
:func:`cellwet.sim.arclength.correct`).

A Newton step :math:`\delta` of :math:`F(x) = 0` is a descent direction of the merit
:math:`m(x) = \|F(x)\|_2`; where the full step does not lower it (far from the root, or where the
finite-difference Jacobian is off), a fraction of it does. The first fraction
:math:`\lambda \in (1, 1/2, 1/4, 1/8)` with :math:`m(x + \lambda \delta) < m(x)` is taken; none:
the solver gives up (each trial is one evaluation of the map, so the search is kept short).
"""

from __future__ import annotations

from typing import Callable, TypeVar

import numpy as np

T = TypeVar("T")

STEP_FRACTIONS = (1.0, 0.5, 0.25, 0.125)


def backtrack(trial: Callable[[float], tuple[float, T]], merit: float, *,
              fractions: tuple[float, ...] = STEP_FRACTIONS) -> tuple[T, float] | None:
    """The first fraction ``lam`` of ``fractions`` whose ``trial(lam) = (merit_t, payload)`` has a
    finite ``merit_t < merit``: ``(payload, merit_t)``; None where no fraction lowers the merit."""
    for lam in fractions:
        m, payload = trial(lam)
        if np.isfinite(m) and m < merit:
            return payload, float(m)
    return None
