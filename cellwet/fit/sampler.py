"""The posterior by emcee's affine-invariant ensemble sampler, with its convergence diagnostics.

Why emcee: a fit has few parameters (3-5), the surrogate makes a posterior evaluation cost
microseconds (no simulation inside the chain), the affine-invariant stretch move needs no tuning
of a proposal to the parameters' very different scales and correlations (pN against Pa s/um), and
the library is small, pure Python and maintained (docs/fit.md).
"""

from __future__ import annotations

import numpy as np


def run_emcee(log_prob, initial, *, n_steps: int, burn: int, thin: int = 1, rng: np.random.Generator):
    """Run the ensemble from ``initial`` (n_walkers x d); ``log_prob`` takes (n, d) -> (n,).

    Returns (chain after burn-in, n_kept x n_walkers x d; its log-probabilities; diagnostics). The
    diagnostics: mean and minimum acceptance fraction, the integrated autocorrelation time per
    parameter (emcee's estimator over the whole chain, in steps), the effective sample size
    ``n_walkers (n_steps - burn) / tau`` and whether the chain is longer than 50 tau (emcee's rule
    for a reliable tau)."""
    import emcee

    initial = np.asarray(initial, float)
    n_walkers, d = initial.shape
    sampler = emcee.EnsembleSampler(n_walkers, d, log_prob, vectorize=True)
    state = np.random.RandomState(int(rng.integers(2 ** 32 - 1)))
    sampler.random_state = state.get_state()
    sampler.run_mcmc(initial, n_steps, progress=False)
    chain = sampler.get_chain()
    lp = sampler.get_log_prob()
    tau = np.asarray(emcee.autocorr.integrated_time(chain, tol=0, quiet=True), float)
    kept = chain[burn::thin]
    lp_kept = lp[burn::thin]
    acc = sampler.acceptance_fraction
    n_eff = n_walkers * (n_steps - burn) / np.maximum(tau, 1.0)
    diag = dict(n_walkers=n_walkers, n_steps=n_steps, burn=burn, thin=thin,
                acceptance_fraction_mean=float(acc.mean()), acceptance_fraction_min=float(acc.min()),
                autocorr_time_steps=tau.tolist(), effective_sample_size=n_eff.tolist(),
                chain_over_50_tau=bool(n_steps > 50 * tau.max()),
                burn_over_2_tau=bool(burn > 2 * tau.max()),
                acceptance_ok=bool(0.15 <= acc.mean() <= 0.7))
    return kept, lp_kept, diag
