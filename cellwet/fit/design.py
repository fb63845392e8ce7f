"""Space-filling designs in the free parameters: a Latin hypercube (scipy.stats.qmc) in the
bounds, and a refinement batch in the box that holds the posterior's bulk."""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc


def latin_hypercube(lower, upper, n_points: int, rng: np.random.Generator) -> np.ndarray:
    """``n_points`` x d points of an optimised Latin hypercube (random-CD) in [lower, upper]."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    sampler = qmc.LatinHypercube(d=len(lower), optimization="random-cd", rng=rng) \
        if _has_rng_arg() else qmc.LatinHypercube(d=len(lower), optimization="random-cd", seed=rng)
    return qmc.scale(sampler.random(n_points), lower, upper)


def _has_rng_arg() -> bool:
    import inspect

    return "rng" in inspect.signature(qmc.LatinHypercube).parameters


def refinement_box(samples, lower, upper, *, quantiles=(0.005, 0.995), widen: float = 0.1):
    """The box of the posterior's bulk: its per-parameter 0.5-99.5% quantiles, widened by ``widen``
    of their span on each side and clipped to the bounds."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    lo, hi = np.quantile(np.asarray(samples, float), quantiles, axis=0)
    span = np.maximum(hi - lo, 1e-6 * (upper - lower))
    return np.maximum(lower, lo - widen * span), np.minimum(upper, hi + widen * span)
