"""``cellwet fit``: the chamber model fitted to a ``cellwet analyze`` folder (docs/fit.md)."""

from __future__ import annotations

from pathlib import Path

from cellwet.fit import fit, read_fit_config
from cellwet.fit.report import write_fit
from cellwet.outputs import OutDir, provenance


def _library_versions() -> dict:
    import importlib.metadata as md

    out = {}
    for name in ("numpy", "scipy", "pandas", "scikit-learn", "emcee", "matplotlib"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def fit_command(analysis_dir: str | Path, *, config: str | Path, out: str | Path, force: bool = False,
                cache: str | Path | None = None, jobs: int = 1, scheduler=None, forward=None,
                progress: bool = True) -> dict:
    """Run a fit and write its files into ``out`` (staged, committed on success).

    ``cache``: the sweep cache of the chamber runs (shared between fits); default ``out/runs``,
    kept with the results. ``forward`` replaces the simulation (tests)."""
    if scheduler is not None:
        from cellwet.sim.sweep import require_scheduler_support

        require_scheduler_support(scheduler)
    cfg = read_fit_config(config)
    with OutDir(out, force=force, command="fit") as outp:
        cache_dir = Path(cache) if cache is not None else outp / "runs"
        res = fit(analysis_dir, cfg, forward=forward, cache_dir=cache_dir, jobs=jobs, scheduler=scheduler,
                  progress=progress)
        prov = provenance(command="fit", libraries=_library_versions(), inputs=res.info.get("inputs", {}),
                          parameters=dict(config=cfg.to_dict(), jobs=jobs, cache=str(cache) if cache else "out/runs",
                                          scheduler=None if scheduler is None else str(scheduler)))
        files = write_fit(outp, res, provenance=prov)
    return dict(result=res, files=files, out=str(out))
