"""Fitting the chamber model to a lab's experiment (``cellwet fit``; docs/fit.md).

A Latin-hypercube design in the free parameters is run through the cached sweep runner, one
Gaussian-process surrogate per condition and observable is fitted to the runs (its leave-one-out
error enters the likelihood), and emcee samples the posterior; days are the replicates.
"""

from cellwet.fit.config import FitConfig, parse_fit_config, read_fit_config
from cellwet.fit.core import FitResult, fit, fit_data

__all__ = ["FitConfig", "FitResult", "fit", "fit_data", "parse_fit_config", "read_fit_config"]
