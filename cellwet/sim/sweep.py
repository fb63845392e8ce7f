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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from cellwet import CellwetError, __version__
from cellwet.outputs import write_json
from cellwet.parallel import as_completed, process_pool, wait_first
from cellwet.progress import Counter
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
        """The cache key: a hash of the resolved parameters and numerics (less the keys the scene
        does not use, :func:`unused_keys`), the code and the libraries."""
        sc = self.resolved()
        params, numerics = asdict(sc.params), asdict(sc.numerics)
        for k in unused_keys(sc.params):
            params.pop(k, None)
            numerics.pop(k, None)
        blob = json.dumps({"params": params, "numerics": numerics,
                           "version": __version__, "model_code": _CODE_HASH,
                           "numpy": np.__version__, "scipy": scipy.__version__}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


def unused_keys(params) -> tuple[str, ...]:
    """Keys that cannot change a scene's result, left out of its cache key so that readings
    differing only there share the run: with one substrate the band rule (every rule gives the one
    band, :func:`cellwet.sim.geometry.combine_bands`) and the chamber's starting shape; without an
    active stress every protrusion key but the oscillation period (which sets the steady rule's
    averaging window, so it can change when a run stops)."""
    out: tuple[str, ...] = ()
    if params.chamber_height_um is None:
        out += ("band_rule", "chamber_start")
    if not params.active:
        # oscillation_period_s stays: it sets the steady rule's averaging period of any scene
        out += ("protrusion_coefficient", "band_rule", "band_fraction", "oscillation_form")
    return out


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


def _execute(s: RunSpec, start: tuple | None = None, *, keep_state: bool = False):
    """One run of a sweep: its summary (with the fields' summaries a figure draws), or with
    ``keep_state`` ``(summary, (phi, ux, uy, sweep_step) or None)`` for the runs continued from it.

    ``start`` continues the run (:mod:`cellwet.sim.continuation`): ``(parent spec, phi, ux, uy,
    sweep_step, parent key)`` of a finished neighbour; the summary's ``started_from`` is that key,
    or "cold". A continued run that fails is run again from the initial shape (said so in
    ``continuation_note``)."""
    t0 = time.perf_counter()
    final = None
    started_from, note = "cold", ""
    try:
        scene = s.resolved()
        begin = None
        if start is not None:
            from cellwet.sim.continuation import start_state

            parent, phi, ux, uy, sweep_step, parent_key = start
            begin = start_state(phi, src_scene=parent.resolved(), dst_scene=scene, sweep_step=sweep_step,
                                ux=ux, uy=uy)
            started_from = parent_key
        try:
            model, state, record, summary = run_scene(scene, begin)
        except SimulationError as exc:
            if begin is None:
                raise
            note = f"from {started_from} it stopped ({str(exc)[:120]}); run again from the initial shape"
            started_from = "cold"
            model, state, record, summary = run_scene(scene)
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
        if keep_state:
            final = (state.phi, state.ux, state.uy, state.sweep_step)
    except SimulationError as exc:
        summary = {"error": str(exc), "steady": False}
    summary["wall_s"] = time.perf_counter() - t0
    if start is not None or keep_state:
        summary["started_from"] = started_from
        if note:
            summary["continuation_note"] = note
    return (summary, final) if keep_state else summary


def _dask_client(scheduler, *, timeout_s: float = 10.0):
    """(a ``distributed.Client`` for an address, whether it was opened here), or an existing
    client given (tests); ``cellwet analyze`` uses it too. A ``tcp://HOST:PORT`` (or
    ``HOST:PORT``) address is first asked for Dask's handshake, which a scheduler sends as soon as
    it accepts a connection: a port where nothing listens, or where another service answers (or
    says nothing, on which distributed would wait for ever), is one line saying which, never
    distributed's own failure (an 'out of memory' from reading another protocol's bytes as a
    frame length)."""
    import socket
    import struct

    try:
        from distributed import Client
    except ImportError:
        raise CellwetError("--scheduler: running a sweep on a Dask cluster needs the `distributed` "
                           "package (pip install 'cellwet[dask]')") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    name = f"--scheduler {str(scheduler)!r}"
    hostport = _scheduler_host_port(scheduler)
    if hostport is not None:
        host, port = hostport
        where = f"{host}:{port}"
        try:
            sock = socket.create_connection((host, port), timeout=timeout_s)
        except socket.timeout:
            raise CellwetError(f"{name}: cannot connect to a Dask scheduler (no answer from {where} within "
                               f"{timeout_s:g} s)") from None
        except OSError as exc:
            raise CellwetError(f"{name}: cannot connect to a Dask scheduler ({where}: "
                               f"{exc.strerror or type(exc).__name__})") from None
        got = b""
        try:
            sock.settimeout(timeout_s)
            while len(got) < 4096:
                (size,) = struct.unpack("<Q", got[:8]) if len(got) >= 8 else (None,)
                if size is not None and (size > 65536 or len(got) >= 8 + size):
                    break
                chunk = sock.recv(4096)
                if not chunk:
                    break
                got += chunk
            problem = None
        except socket.timeout:
            problem = f"{where} accepted the connection but sent no Dask handshake within {timeout_s:g} s"
        except OSError as exc:
            problem = f"{where} accepted the connection, then {exc.strerror or type(exc).__name__}"
        finally:
            sock.close()
        if problem is None and not got:
            problem = f"{where} accepted the connection and closed it without a Dask handshake"
        elif problem is None and (len(got) < 8 or struct.unpack("<Q", got[:8])[0] > 65536
                                  or b"pickle-protocol" not in got[8:]):
            problem = f"{where} answers, but not with Dask's handshake ({got[:24]!r}...)"
        if problem is not None:
            raise CellwetError(f"{name}: cannot talk to a Dask scheduler there ({problem}; another "
                               "service on that port?)")
    try:
        return Client(scheduler, timeout=f"{timeout_s:g}s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise CellwetError(f"{name}: cannot connect to a Dask scheduler "
                           f"({' '.join(str(exc).split())[:200]})") from None
    except Exception as exc:  # MemoryError included: whatever answered is no scheduler
        raise CellwetError(f"{name}: cannot talk to a Dask scheduler there ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:120]})") from None


CACHE_FORMAT = 2  # entries carry ``cache_format`` and ``cache_sha256``; those without are recomputed
_NUM, _NUM_OR_NULL = "a number", "a number or null"
# the keys every cached result has, with their types; a finished run (``error`` "") has the others too
_SCHEMA = {"error": str, "steady": bool, "wall_s": _NUM}
_SCHEMA_FINISHED = {"speed_um_per_s": _NUM_OR_NULL, "effective_height_um": _NUM_OR_NULL,
                    "cell_length_um": _NUM_OR_NULL, "contact_length_bottom_um": _NUM_OR_NULL,
                    "contact_length_top_um": _NUM_OR_NULL, "sim_time_s": _NUM, "stop_reason": str,
                    "params": dict, "numerics": dict, "outline_um": list, "y_um": list, "flow_field": dict,
                    "lambda_beta_pN": _NUM_OR_NULL, "predicted_speed_um_per_s": _NUM_OR_NULL}


def _cache_checksum(key: str, result: dict) -> str:
    """sha256 of the run's key and the canonical JSON (sorted keys, no spaces) of its result."""
    canonical = json.dumps(result, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(f"{key}\n{canonical}".encode()).hexdigest()


def cache_entry(key: str, result: dict) -> dict:
    """The cache file's content for a result: the result as strict JSON (NaN as null) with
    ``cache_format`` and ``cache_sha256`` (:func:`_cache_checksum`) added."""
    from cellwet.outputs import json_text

    r = json.loads(json_text(result))
    r.pop("cache_format", None)
    r.pop("cache_sha256", None)
    return {**r, "cache_format": CACHE_FORMAT, "cache_sha256": _cache_checksum(key, r)}


def _type_problem(name: str, v, want) -> str | None:
    if want in (_NUM, _NUM_OR_NULL):
        ok = (v is None and want == _NUM_OR_NULL) or (
            isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v))
    else:
        ok = isinstance(v, want)
    if ok:
        return None
    what = want if isinstance(want, str) else {str: "a string", bool: "true or false", dict: "an object",
                                                 list: "a list"}[want]
    return f"key {name!r} is {json.dumps(v)[:40]} (expected {what})"


def entry_problem(key: str, entry) -> str | None:
    """Why a cache entry cannot be used (None when it can): not a JSON object, no or a wrong
    checksum (an entry of an older cellwet, an edited or damaged one), a key of :data:`_SCHEMA`
    (and for a finished run :data:`_SCHEMA_FINISHED`) missing or of the wrong type."""
    if not isinstance(entry, dict):
        return "not a JSON object"
    if "cache_sha256" not in entry:
        return ("no checksum (an entry of a cellwet older than the cache format "
                f"{CACHE_FORMAT}, or not written by cellwet)")
    if entry.get("cache_format") != CACHE_FORMAT:
        return f"cache format {json.dumps(entry.get('cache_format'))[:20]} (expected {CACHE_FORMAT})"
    r = {k: v for k, v in entry.items() if k not in ("cache_format", "cache_sha256")}
    try:
        ok = entry["cache_sha256"] == _cache_checksum(key, r)
    except (TypeError, ValueError):  # NaN or another value canonical JSON cannot hold
        ok = False
    if not ok:
        return "its checksum does not match its content (edited or damaged)"
    schema = dict(_SCHEMA)
    if r.get("error") == "":
        schema.update(_SCHEMA_FINISHED)
    for k, want in schema.items():
        if k not in r:
            return f"key {k!r} missing"
        if (p := _type_problem(k, r[k], want)) is not None:
            return p
    if r["error"] and r["steady"]:
        return "a failed run (non-empty 'error') marked steady"
    return None


def _read_cached(f: Path, stream) -> dict | None:
    """A cached result, or None when there is none. A bad cache file is named on ``stream``,
    discarded and recomputed: a corrupt one (empty, truncated, not JSON: an interrupted write by
    another tool, a full disk) and one :func:`entry_problem` refuses (no or a wrong checksum, a
    required key missing or mistyped)."""
    if not f.exists():
        return None
    try:
        entry = json.loads(f.read_text(encoding="utf-8"))
        why = None if (p := entry_problem(f.stem, entry)) is None else f"is not a valid entry: {p}"
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        why = f"is corrupt ({type(exc).__name__})"
    if why is None:
        return {k: v for k, v in entry.items() if k not in ("cache_format", "cache_sha256")}
    if stream is not None:
        print(f"sweep: cache file {f} {why}; discarded, the run is recomputed",
              file=stream, flush=True)
    try:
        f.unlink()
    except OSError:
        pass
    return None


def _scheduler_host_port(scheduler) -> tuple[str, int] | None:
    """(host, port) of a ``tcp://HOST:PORT`` (or ``HOST:PORT``) address; None for another
    protocol's (``inproc://``, ``tls://``: distributed reads those). An address of neither form is
    refused, one line naming ``--scheduler``."""
    text = str(scheduler).strip()
    hostport = text[len("tcp://"):] if text.startswith("tcp://") else (text if "://" not in text else None)
    if hostport is None:
        return None
    host, _, port = hostport.rpartition(":")
    host = host.strip("[]")
    if not host or not (port.isascii() and port.isdigit()) or not 0 < int(port) < 65536:
        raise CellwetError(f"--scheduler {str(scheduler)!r}: expected tcp://HOST:PORT (a Dask scheduler's address)")
    return host, int(port)


def require_scheduler_support(scheduler=None) -> None:
    """Refuse ``--scheduler`` early (before any run, before any folder is made) when ``distributed``
    is not installed, or when ``scheduler`` (an address given as text) is not of the form
    ``tcp://HOST:PORT``; whether a scheduler answers there is asked when the sweep starts."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise CellwetError("--scheduler: running a sweep on a Dask cluster needs the `distributed` "
                           "package (pip install 'cellwet[dask]')") from None
    if isinstance(scheduler, str):  # a Client given (tests) is the caller's own
        _scheduler_host_port(scheduler)


def _state_file(cache_dir: Path, key: str) -> Path:
    """Where a continued sweep keeps a run's final state (beside its cache entry, whose format
    and checksum it leaves alone)."""
    return cache_dir / "states" / f"{key}.npz"


def _save_state(cache_dir: Path, key: str, final: tuple) -> None:
    import io

    from cellwet.outputs import atomic_write_bytes

    phi, ux, uy, sweep_step = final
    buf = io.BytesIO()
    np.savez_compressed(buf, phi=phi, ux=ux, uy=uy, sweep_step=np.int64(sweep_step))
    f = _state_file(cache_dir, key)
    f.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(f, buf.getvalue())


def _load_state(cache_dir: Path, key: str) -> tuple | None:
    f = _state_file(cache_dir, key)
    try:
        with np.load(f) as z:
            return z["phi"], z["ux"], z["uy"], int(z["sweep_step"])
    except (OSError, KeyError, ValueError):
        return None


def _spec_runs(specs: list[RunSpec]) -> list[tuple[str, str, dict]]:
    return [(s.scene, s.preset, dict(s.sets)) for s in specs]


class _Inline:
    """An executor that runs each submission at once in this process (one job)."""

    def submit(self, fn, *args, **kw):
        from concurrent.futures import Future

        f: Future = Future()
        f.set_result(fn(*args, **kw))
        return f

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def run_sweep(specs: list[RunSpec], cache_dir: Path, *, jobs: int = 1, progress: bool = True,
              stream=None, scheduler=None, continuation: bool = False) -> list[dict]:
    """Run (or fetch from the cache) every spec; results in the order of ``specs``.

    Runs go to a local process pool of ``jobs`` workers, or, with ``scheduler`` (an address such
    as ``tcp://host:8786``), to a Dask distributed cluster; either way each result is cached here
    as it arrives.

    With ``continuation`` (off by default) each run starts from the final state of its nearest
    finished neighbour (:func:`cellwet.sim.continuation.continuation_plan`: the same scene and
    overrides but one numeric parameter) where that neighbour is steady, and records
    ``started_from`` (the neighbour's cache key, or "cold"); a run waits for its neighbour, so a
    sweep along one parameter runs as one chain. Its cache key is the cold run's: the steady state
    is the same (docs/continuation.md); so a continued run that stops at its time limit short of a
    steady state (a start-dependent result) is run again cold, and that is what is cached (its
    ``continuation_note`` says so). The final states are kept beside the cache
    (``states/KEY.npz``) for later sweeps to continue from; local processes only."""
    stream = stream or sys.stderr
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    if continuation and scheduler is not None:
        raise CellwetError("sweep: continuation runs on local processes only; drop --scheduler or continuation")
    keys = [s.key() for s in specs]
    results: dict[str, dict] = {}
    todo = []
    for s, k in zip(specs, keys):
        f = cache_dir / f"{k}.json"
        cached = _read_cached(f, stream)  # a bad entry is named even without progress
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
        print(f"sweep: {n_total} runs, {n_done} cached, {len(todo)} to run on {jobs} process(es)"
              f"{', continued from neighbours' if continuation else ''}", file=stream, flush=True)

    # a tqdm bar on a terminal; in a log, a plain line every 30 s and for each stopped run
    counter = Counter(n_total, done=n_done, desc="sweep: runs done", stream=stream) if progress and todo else None

    def store(k, r):
        write_json(cache_dir / f"{k}.json", cache_entry(k, r))
        results[k] = r
        if counter is not None:
            counter.update(f"error: {r['error'][:60]}" if r.get("error") else f"last {r.get('wall_s', 0):.0f} s")

    if continuation and todo:
        _run_continued(specs, keys, todo, results, store, cache_dir, jobs=jobs)
    elif scheduler is not None and todo:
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
        with process_pool(jobs) as ex:  # stopped, it runs no more of todo: the cache resumes it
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


def _run_continued(specs, keys, todo, results, store, cache_dir: Path, *, jobs: int) -> None:
    """The runs of ``todo`` with continuation: each waits for its parent in the plan (over every
    spec, the cached ones too) and starts from its final state when the parent is steady and its
    state is kept; otherwise cold."""
    from cellwet.sim.continuation import continuation_plan

    unique: dict[str, RunSpec] = {}
    for s, k in zip(specs, keys):
        unique.setdefault(k, s)
    ukeys = list(unique)
    plan = continuation_plan(_spec_runs([unique[k] for k in ukeys]))
    parent_of = {ukeys[i]: (None if j is None else ukeys[j]) for i, j in plan}
    todo_keys = {k for _, k in todo}
    children: dict[str, list[str]] = {}
    for _, k in todo:  # in todo's order (costliest first), not a set's
        pk = parent_of[k]
        if pk in todo_keys:
            children.setdefault(pk, []).append(k)
    finals: dict[str, tuple] = {}
    redone: dict[str, str] = {}  # key -> why its continued run was run again cold

    def start_of(k):
        pk = parent_of[k]
        if pk is None or not results.get(pk, {}).get("steady") or results[pk].get("error"):
            return None
        final = finals.get(pk) or _load_state(cache_dir, pk)
        return None if final is None else (unique[pk], *final, pk)

    pool = process_pool(jobs) if jobs > 1 and len(todo) > 1 else _Inline()
    with pool as ex:
        futs = {}

        # at most one run per process in flight, so that each result is cached (and counted) as
        # it finishes, also in one process, where a submission runs at once: the roots first,
        # costliest first (todo is in that order), a finished run's children before them (a chain
        # is the sweep's longest path)
        ready = [k for _, k in todo if parent_of[k] not in todo_keys]
        while ready or futs:
            while ready and len(futs) < max(1, jobs):
                k = ready.pop(0)
                futs[ex.submit(_execute, unique[k], start_of(k), keep_state=True)] = k
            done, _ = wait_first(list(futs))
            for fut in done:
                k = futs.pop(fut)
                summary, final = fut.result()
                if summary.get("started_from", "cold") != "cold" and not summary.get("steady") \
                        and not summary.get("error"):
                    # stopped at its time limit short of a steady state: its result depends on where
                    # it started, and the cache key is the cold run's, so the cold run is what is kept
                    redone[k] = (f"from {summary['started_from']} it reached no steady state by its time "
                                 "limit; run again from the initial shape")
                    futs[ex.submit(_execute, unique[k], None, keep_state=True)] = k
                    continue
                if k in redone:
                    summary["continuation_note"] = "; ".join(
                        n for n in (redone.pop(k), summary.get("continuation_note")) if n)
                if final is not None:
                    finals[k] = final
                    _save_state(cache_dir, k, final)
                store(k, summary)
                ready[:0] = children.get(k, [])
