r"""Gaussian-process surrogates of the chamber model, one per condition and observable.

Inputs are the free parameters that the condition depends on (its coating's bottom adhesion, the
top adhesion, the global parameters), scaled to the unit cube by their bounds; the target is the
run's value, standardised. The kernel is :math:`c\,\mathrm{RBF}(\ell_1..\ell_d) + w\,\delta`
(anisotropic squared exponential plus a small white term for the runs' own scatter), its
hyperparameters fitted by maximum marginal likelihood (scikit-learn's GaussianProcessRegressor,
restarts from a seeded rng).

The leave-one-out error is closed-form for fixed hyperparameters (Rasmussen & Williams 2006,
Eq. 5.12): with :math:`K` the training covariance and :math:`\alpha = K^{-1} y`,

.. math::

    y_i - \mu_{-i}(x_i) = \frac{\alpha_i}{[K^{-1}]_{ii}},

and the RMS of these residuals (in the observable's units) is the surrogate's error
:math:`e_\mathrm{LOO}` that enters the likelihood as extra variance (:mod:`cellwet.fit.likelihood`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Surrogate:
    """A fitted GP for one (condition, observable): predict with :meth:`predict` on unscaled inputs."""

    inputs: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    x_train: np.ndarray  # scaled to the unit cube
    y_mean: float
    y_std: float
    n_train: int
    loo_rmse: float
    loo_residuals: np.ndarray
    kernel: str = ""
    gp: object = field(default=None, repr=False)
    notes: tuple[str, ...] = ()
    constant: float | None = None
    fast: tuple | None = field(default=None, repr=False)

    def scale(self, x) -> np.ndarray:
        return (np.asarray(x, float) - self.lower) / (self.upper - self.lower)

    def predict(self, x) -> np.ndarray:
        """The surrogate's mean at ``x`` (n x d, unscaled; d = len(inputs))."""
        x = np.atleast_2d(np.asarray(x, float))
        if self.constant is not None:
            return np.full(len(x), self.constant)
        xs = self.scale(x)
        if self.fast is None and self.gp is not None:
            self.fast = self._fast_parts() or ()
        if self.fast:  # c exp(-|x - x_i|^2 / 2 l^2) @ alpha: the GP's mean, without sklearn's overhead
            c, ell, alpha = self.fast
            d2 = (((xs[:, None, :] - self.x_train[None, :, :]) / ell) ** 2).sum(-1)
            return (c * np.exp(-0.5 * d2)) @ alpha * self.y_std + self.y_mean
        return self.gp.predict(xs) * self.y_std + self.y_mean

    def _fast_parts(self):
        """(c, length scales, alpha) when the kernel is c RBF + white (the default), else None."""
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Product, Sum

        k = getattr(self.gp, "kernel_", None)
        if not (isinstance(k, Sum) and isinstance(k.k1, Product) and isinstance(k.k1.k1, ConstantKernel)
                and isinstance(k.k1.k2, RBF)):
            return None
        return k.k1.k1.constant_value, np.asarray(k.k1.k2.length_scale, float), self.gp.alpha_

    def summary(self) -> dict:
        return dict(inputs=list(self.inputs), n_train=self.n_train, loo_rmse=self.loo_rmse,
                    loo_rmse_relative=self.loo_rmse / abs(self.y_mean) if self.y_mean else None,
                    kernel=self.kernel, notes=list(self.notes))


def fit_surrogate(x, y, lower, upper, inputs, *, rng: np.random.Generator, n_restarts: int = 3) -> Surrogate:
    """Fit a GP to runs ``y`` (n) at ``x`` (n x d, unscaled) and measure its LOO error.

    With d = 0 (the condition depends on no free parameter) or constant ``y`` the surrogate is the
    runs' mean, its LOO error their spread. Warnings of the optimiser (a length scale at its bound)
    are kept in :attr:`Surrogate.notes`, not raised."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    x = np.asarray(x, float).reshape(len(y), -1)
    y = np.asarray(y, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    d = x.shape[1]
    if len(y) == 0:
        raise ValueError("no runs to fit")
    m, s = float(np.mean(y)), float(np.std(y))
    if d == 0 or s <= 1e-12 * max(abs(m), 1e-300) or len(y) < 3:
        resid = y - m
        return Surrogate(tuple(inputs), lower, upper, (x - lower) / np.where(upper > lower, upper - lower, 1),
                         m, 1.0, len(y), float(np.sqrt(np.mean(resid ** 2))) if len(y) > 1 else 0.0,
                         resid, kernel="constant", constant=m)
    xs = (x - lower) / (upper - lower)
    ys = (y - m) / s
    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.full(d, 0.5), (1e-2, 1e2))
              + WhiteKernel(1e-4, (1e-8, 1e-1)))
    gp = GaussianProcessRegressor(kernel, alpha=1e-10, normalize_y=False, n_restarts_optimizer=n_restarts,
                                  random_state=int(rng.integers(2 ** 31 - 1)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        gp.fit(xs, ys)
    notes = tuple(sorted({" ".join(str(w.message).split())[:200] for w in caught}))
    K = gp.kernel_(xs) + 1e-10 * np.eye(len(ys))
    Kinv = np.linalg.inv(K)
    resid = (Kinv @ ys) / np.diag(Kinv) * s
    return Surrogate(tuple(inputs), lower, upper, xs, m, s, len(y), float(np.sqrt(np.mean(resid ** 2))), resid,
                     kernel=str(gp.kernel_), gp=gp, notes=notes)
