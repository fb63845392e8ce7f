"""Parameter sweeps: one runner for every figure.

Runs go to a process pool (``jobs``); each finished run is cached as JSON under a hash of its
resolved parameters and numerics, the cellwet version, a hash of the simulator's source
(:func:`model_code_hash`) and the numpy and scipy versions, so an interrupted sweep resumes without
recomputing and a repeated one costs nothing. A failed run (a blow-up, a cell that spreads out of
the box) is cached too, with its message: it is a result, not a crash.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from cellwet import CellwetError, __version__
from cellwet.outputs import write_json
from cellwet.sim import observables as obs
from cellwet.sim.front_stress import front_stress_prediction
from cellwet.sim.results import run_scene
from cellwet.sim.run import SimulationError
from cellwet.sim.scene import build_scene

def model_code_hash() -> str:
    """A hash of the simulator's source (every module of ``cellwet.sim``): a cached run is reused
    only by the code that made it, so no revision number has to be bumped by hand when a change
    alters results without changing a parameter."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")) + sorted(root.rglob("*.toml")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


_CODE_HASH = model_code_hash()


@dataclass(frozen=True)
class RunSpec:
    """One simulation of a sweep: a scene, overrides and a preset, plus labels for the table."""

    scene: str
    sets: tuple = ()
    preset: str = "standard"
    labels: tuple = field(default=(), compare=False)

    def resolved(self):
        return build_scene(self.scene, preset_name=self.preset, sets=dict(self.sets))

    def cost_bound(self) -> float:
        """An upper bound of the run's work, in grid-point steps: ``nx ny max_time_s / dt_s`` (a
        run that settles stops earlier; the bound only orders a sweep's runs)."""
        n = self.resolved().numerics
        return n.nx * n.ny * n.max_time_s / n.dt_s

    def key(self) -> str:
        sc = self.resolved()
        blob = json.dumps({"params": asdict(sc.params), "numerics": asdict(sc.numerics),
                           "version": __version__, "model_code": _CODE_HASH,
                           "numpy": np.__version__, "scipy": scipy.__version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


def spec(scene: str, preset: str = "standard", labels: dict | None = None, **sets: Any) -> RunSpec:
    return RunSpec(scene, tuple(sorted(sets.items())), preset, tuple(sorted((labels or {}).items())))


def coarse_flow_field(model, state, speed_um_per_s: float, *, max_points: int = 48) -> dict:
    """phi and the flow in the cell's frame (u_x - v, u_y) on a coarse sub-grid, for pictures
    of the flow (Fig. S4) without storing the full fields."""
    g = model.grid
    sx = max(1, g.nx // max_points)
    sy = max(1, g.ny // max(8, max_points * g.ny // g.nx))
    sl = (slice(None, None, sy), slice(None, None, sx))
    r = lambda a: np.round(a[sl], 4).tolist()  # noqa: E731
    return {"x_um": g.x[::sx].round(3).tolist(), "y_um": g.y[::sy].round(3).tolist(),
            "phi": r(state.phi), "ux_cell_frame_um_per_s": r(state.ux - speed_um_per_s),
            "uy_um_per_s": r(state.uy), "substrate": r(model.geometry_of(state).chi)}


def _execute(s: RunSpec) -> dict:
    t0 = time.perf_counter()
    try:
        model, state, record, summary = run_scene(s.resolved())
        chi_cells = model.geometry_of(state).chi_cells
        # Fig. S6's profile with the caption's lab-frame u_x, and in the cell's frame
        summary["vertical_flow_profile_um_per_s"] = obs.vertical_flow_profile(
            state.phi, state.ux, model.grid, chi_cells).tolist()
        summary["vertical_flow_profile_cell_frame_um_per_s"] = obs.vertical_flow_profile(
            state.phi, state.ux - summary["speed_um_per_s"], model.grid, chi_cells).tolist()
        summary["y_um"] = model.grid.y.tolist()
        summary["outline_um"] = obs.outline(state.phi, model.grid)[::2].round(3).tolist()
        summary["flow_field"] = coarse_flow_field(model, state, summary["speed_um_per_s"])
        summary.update(front_stress_prediction(state.phi, model.grid, model.params, model.geometry_of(state),
                                               summary["effective_height_um"]))
        summary["error"] = ""
    except SimulationError as exc:
        summary = {"error": str(exc), "steady": False}
    summary["wall_s"] = time.perf_counter() - t0
    return summary


def _dask_client(scheduler):
    """A ``distributed.Client`` for an address (or an existing client/cluster, for tests)."""
    try:
        from distributed import Client
    except ImportError:
        raise CellwetError("--scheduler: running a sweep on a Dask cluster needs the `distributed` "
                           "package (pip install 'cellwet[dask]')") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout="10s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise CellwetError(f"--scheduler {scheduler!r}: cannot connect to a Dask scheduler ({exc})") from exc


def _read_cached(f: Path, stream) -> dict | None:
    """A cached result, or None when there is none; a corrupt cache file (empty, truncated, not
    JSON: an interrupted write by another tool, a full disk) is named, discarded and recomputed."""
    if not f.exists():
        return None
    try:
        r = json.loads(f.read_text(encoding="utf-8"))
        if not isinstance(r, dict):
            raise ValueError("not a JSON object")
        return r
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        if stream is not None:
            print(f"sweep: cache file {f} is corrupt ({type(exc).__name__}); discarded, the run is "
                  "recomputed", file=stream, flush=True)
        try:
            f.unlink()
        except OSError:
            pass
        return None


def require_scheduler_support() -> None:
    """Refuse ``--scheduler`` early (before any run) when ``distributed`` is not installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise CellwetError("--scheduler: running a sweep on a Dask cluster needs the `distributed` "
                           "package (pip install 'cellwet[dask]')") from None


def run_sweep(specs: list[RunSpec], cache_dir: Path, *, jobs: int = 1, progress: bool = True,
              stream=None, scheduler=None) -> list[dict]:
    """Run (or fetch from the cache) every spec; results in the order of ``specs``.

    Runs go to a local process pool of ``jobs`` workers, or, with ``scheduler`` (an address such
    as ``tcp://host:8786``), to a Dask distributed cluster; either way each result is cached here
    as it arrives."""
    stream = stream or sys.stderr
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    keys = [s.key() for s in specs]
    results: dict[str, dict] = {}
    todo = []
    for s, k in zip(specs, keys):
        f = cache_dir / f"{k}.json"
        cached = _read_cached(f, stream if progress else None)
        if cached is not None:
            results[k] = cached
        elif k not in [t[1] for t in todo]:
            todo.append((s, k))
    n_total, n_done = len(set(keys)), len(results)
    # the costliest first (longest-processing-time order): a long run started last would hold the
    # sweep's end with the other processes idle (the demo's six chambers: 142 -> 119 s predicted
    # from their measured walls); results still come back in the order of specs
    todo.sort(key=lambda t: -t[0].cost_bound())
    if progress:
        print(f"sweep: {n_total} runs, {n_done} cached, {len(todo)} to run on {jobs} process(es)",
              file=stream, flush=True)

    def store(k, r):
        nonlocal n_done
        write_json(cache_dir / f"{k}.json", r)
        results[k] = r
        n_done += 1
        if progress:
            bar = "#" * int(30 * n_done / n_total)
            print(f"[{bar:<30}] {n_done}/{n_total} runs ({r.get('wall_s', 0):.0f} s"
                  f"{', ' + r['error'][:60] if r.get('error') else ''})", file=stream, flush=True)

    if scheduler is not None and todo:
        client, own = _dask_client(scheduler)  # the friendly check before any other import
        from distributed import as_completed as dask_completed

        try:
            futs = {client.submit(_execute, s, key=f"cellwet-run-{k}", pure=False): k for s, k in todo}
            for fut in dask_completed(list(futs)):
                store(futs[fut], fut.result())
        finally:
            if own:
                client.close()
    elif jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = {ex.submit(_execute, s): k for s, k in todo}
            for fut in as_completed(futs):
                store(futs[fut], fut.result())
    else:
        for s, k in todo:
            store(k, _execute(s))
    out = []
    for s, k in zip(specs, keys):
        r = dict(results[k])
        r.update(dict(s.labels))
        out.append(r)
    return out
