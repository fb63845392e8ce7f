"""Forward models of a fit: a list of chamber settings in, a list of run results out.

A point is a dict of the chamber scene's keys (``chamber_height_um``, ``adhesion_pN``,
``adhesion_top_pN``, the global free parameters and the fixed keys); a result has at least
``speed_um_per_s``, ``contact_length_bottom_um``, ``contact_length_top_um``, ``steady``, ``error``
and ``stop_reason`` (the sweep runner's summary keys). :class:`SweepForward` runs the simulator
through :func:`cellwet.sim.sweep.run_sweep` (its cache, ``jobs``, a Dask ``scheduler``); tests
inject an analytic function of the same shape (:func:`analytic_forward`), so no simulation runs.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

ForwardModel = Callable[[list[dict]], list[dict]]


@dataclass
class SweepForward:
    """The chamber simulation at ``preset``, each run cached under ``cache_dir``."""

    preset: str
    cache_dir: str | Path
    jobs: int = 1
    scheduler: Any = None
    progress: bool = True
    stream: Any = None

    def specs(self, points: list[dict]):
        from cellwet.sim.sweep import spec

        return [spec("chamber", self.preset, {"point": i}, **p) for i, p in enumerate(points)]

    def __call__(self, points: list[dict]) -> list[dict]:
        from cellwet.sim.sweep import run_sweep

        specs = self.specs(points)
        results = run_sweep(specs, Path(self.cache_dir), jobs=self.jobs, progress=self.progress,
                            stream=self.stream or sys.stderr, scheduler=self.scheduler)
        return [{**r, "cache_key": s.key()} for s, r in zip(specs, results)]

    def describe(self) -> dict:
        return dict(kind="chamber simulation (cellwet.sim.sweep.run_sweep)", preset=self.preset,
                    cache_dir=str(self.cache_dir), jobs=self.jobs,
                    scheduler=None if self.scheduler is None else str(self.scheduler))


def analytic_forward(*, speed_scale_um2_per_s: float = 1.0, adhesion_scale_pN: float = 10.0,
                     top_scale_pN: float = 40.0, ratio_exponent: float = 0.5) -> ForwardModel:
    r"""A cheap stand-in for the simulator (tests, the coverage study):

    .. math::

        v = \frac{c}{h\,(1 + A/a_0 + A_\mathrm{top}/t_0)}, \qquad
        L_\mathrm{bottom}/L_\mathrm{top} = (A / A_\mathrm{top})^{p}

    with :math:`c` = ``speed_scale_um2_per_s`` times ``protrusion_coefficient / 250`` when that key is
    in the point; every run steady."""
    def forward(points: list[dict]) -> list[dict]:
        out = []
        for p in points:
            h, a, t = p["chamber_height_um"], p["adhesion_pN"], p["adhesion_top_pN"]
            c = speed_scale_um2_per_s * p.get("protrusion_coefficient", 250.0) / 250.0
            v = c / (h * (1 + a / adhesion_scale_pN + t / top_scale_pN))
            ratio = (a / t) ** ratio_exponent
            out.append(dict(speed_um_per_s=v, contact_length_bottom_um=10.0 * ratio, contact_length_top_um=10.0,
                            steady=True, error="", stop_reason="analytic"))
        return out

    forward.describe = lambda: dict(kind="analytic", speed_scale_um2_per_s=speed_scale_um2_per_s,  # type: ignore
                                    adhesion_scale_pN=adhesion_scale_pN, top_scale_pN=top_scale_pN,
                                    ratio_exponent=ratio_exponent)
    return forward


def surrogate_forward(runs, *, inputs=("adhesion_pN",), rng) -> ForwardModel:
    r"""A forward model that is a Gaussian-process emulator of real chamber runs, per chamber height.

    Parameters
    ----------
    runs
        A DataFrame of runs: ``chamber_height_um``, the ``inputs`` columns, ``speed_um_per_s``,
        ``contact_ratio_bottom_over_top`` and ``status`` (only ``used`` rows train). A fit's
        ``design`` table has the coating's adhesion as ``adhesion_pN[COATING]``: pass it through
        :func:`design_runs` first.
    inputs
        The chamber settings the emulator depends on (the others are those of the runs).
    rng
        The random generator of the GP fits' restarts.

    Returns
    -------
    ForwardModel
        ``points -> results`` with ``speed_um_per_s``, ``contact_length_bottom_um`` =
        10 ratio and ``contact_length_top_um`` = 10, every result steady. The point's height must be
        one of the runs'. It draws the coverage study's replicate experiments from the shape of the
        real model (its non-linear adhesion response) at no simulation cost.
    """
    import numpy as np

    from cellwet.fit.surrogate import fit_surrogate

    used = runs[runs["status"] == "used"]
    models = {}
    for h, g in used.groupby("chamber_height_um"):
        x = g[list(inputs)].to_numpy(float)
        lo, hi = x.min(axis=0), x.max(axis=0)
        models[float(h)] = {o: fit_surrogate(x[np.isfinite(g[o].to_numpy(float))],
                                             g[o].to_numpy(float)[np.isfinite(g[o].to_numpy(float))],
                                             lo, hi, inputs, rng=rng)
                            for o in ("speed_um_per_s", "contact_ratio_bottom_over_top")}

    def forward(points: list[dict]) -> list[dict]:
        out = []
        for p in points:
            m = models[float(p["chamber_height_um"])]
            x = np.array([[p[k] for k in inputs]], float)
            v = float(m["speed_um_per_s"].predict(x)[0])
            ratio = max(float(m["contact_ratio_bottom_over_top"].predict(x)[0]), 0.0)
            out.append(dict(speed_um_per_s=v, contact_length_bottom_um=10.0 * ratio, contact_length_top_um=10.0,
                            steady=True, error="", stop_reason="surrogate of chamber runs"))
        return out

    forward.describe = lambda: dict(kind="GP emulator of chamber runs", inputs=list(inputs),  # type: ignore
                                    heights_um=sorted(models), n_runs=int(len(used)))
    forward.models = models  # type: ignore
    return forward


def design_runs(design):
    """A fit's ``design`` table with each run's bottom adhesion as ``adhesion_pN`` (from its
    coating's ``adhesion_pN[COATING]`` column), for :func:`surrogate_forward`."""
    import numpy as np

    d = design.copy()
    d["adhesion_pN"] = [r[f"adhesion_pN[{r['bottom_coating']}]"] if f"adhesion_pN[{r['bottom_coating']}]" in d
                        else np.nan for _, r in d.iterrows()]
    return d
