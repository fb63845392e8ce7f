"""``cellwet analyze``: a whole experiment from its manifest. The per-file tables of
:mod:`cellwet.analysis.pipeline`, gathered into cells, conditions and days, the statistics of
:mod:`cellwet.stats` and the report of :mod:`cellwet.report.experiment`."""

from __future__ import annotations

import logging
from dataclasses import replace
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from cellwet import CellwetError, stats
from cellwet.analysis import contact as contact_mod
from cellwet.analysis.api import read_csv_or_empty
from cellwet.analysis.io import open_stack
from cellwet.analysis.config import default_settings, read_config
from cellwet.analysis.pipeline import (CELLPOSE, CLASSICAL, TRACKED_KINDS, TrackSettings,
                                       average_over_time_points, checked_frame, checked_segmenter,
                                       contact_table, filter_and_measure, read_manifest, track_file)
from cellwet.analysis.provenance import run_record, settings_record
from cellwet.analysis.trainable import MODEL_FILE
from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.parallel import as_completed, process_pool
from cellwet.progress import progress
from cellwet.report.experiment import write_report


log = logging.getLogger(__name__)


def require_scheduler_support(scheduler=None) -> None:
    """Refuse ``--scheduler`` before any work when ``distributed`` is not installed, or when
    ``scheduler`` (an address given as text) is not of the form ``tcp://HOST:PORT`` (the sweep's
    check)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise CellwetError("--scheduler: running the analysis on a Dask cluster needs the `distributed` "
                           "package (pip install 'cellwet[dask]')") from None
    if isinstance(scheduler, str):
        from cellwet.sim.sweep import _scheduler_host_port

        _scheduler_host_port(scheduler)


def _dask_client(scheduler):
    """(client, whether we opened it) for an address, or a ``distributed.Client`` given (tests):
    the sweep's, which asks a ``tcp://`` address for Dask's handshake first, so that a port where
    another service answers is one line saying so."""
    from cellwet.sim.sweep import _dask_client as connect

    return connect(scheduler)


def _opt(v):
    return None if v is None or (isinstance(v, float) and not np.isfinite(v)) else float(v)


def _analyze_dic_row(row: dict, settings: TrackSettings):
    try:
        return _analyze_dic_row_unnamed(row, settings)
    except CellwetError as e:
        if str(row["path"]) in str(e):
            raise
        raise CellwetError(f"{row['path']}: {e}") from None


def _analyze_dic_row_unnamed(row: dict, settings: TrackSettings):
    tracks, info = track_file(row["path"], settings=settings, pixel_size_um=_opt(row["pixel_size_um"]),
                              frame_interval_s=_opt(row["frame_interval_s"]),
                              channel=row.get("channel"), series=row.get("series"),
                              masks=row.get("masks"), z=row.get("z"), z_project=row.get("z_project"),
                              z_via=row.get("manifest_row"))
    seg, cells = filter_and_measure(tracks, settings=settings, frame_interval_s=info["frame_interval_s"],
                                    chamber_x0_um=_opt(row.get("chamber_x0_um")) or 0.0,
                                    chamber_length_um=_opt(row["chamber_length_um"]))
    return tracks, seg, cells, info


def kind_settings(*, settings: TrackSettings | None = None, config: dict | None = None,
                  linker: str | None = None) -> dict:
    """The settings of each tracked kind: the config file's (:func:`cellwet.analysis.config.read_config`),
    else ``settings`` for ``dic`` (the caller's, default the paper's protocol) and the protocol
    with the kind's modality for the others; ``linker`` (``analyze --linker``) replaces every
    kind's linker."""
    out = {k: default_settings(k) for k in TRACKED_KINDS}
    if settings is not None:
        out["dic"] = settings
    if config is not None:
        out.update(config["kinds"])
    if linker is not None:
        out = {k: replace(v, linker=linker) for k, v in out.items()}
    return out


def _row_settings(row: dict, by_kind: dict) -> TrackSettings:
    s = by_kind[row["kind"]]
    if not row.get("segmenter"):
        return s
    return replace(s, segmenter=row["segmenter"], cellpose_model=None)  # the row's own segmenter


def analyze_manifest(manifest: str, *, out: str, force: bool = False, jobs: int = 1,
                     settings: TrackSettings | None = None, config: str | None = None,
                     linker: str | None = None, scheduler=None) -> dict:
    """``cellwet analyze``: cells.csv, conditions.csv, days.csv, stats.csv, report.md + figures.

    ``config``: an analysis configuration file (TOML, :mod:`cellwet.analysis.config`) giving each
    kind's settings; ``linker`` replaces each kind's linker; ``scheduler`` (``tcp://HOST:PORT`` or
    a ``distributed.Client``) runs the per-stack work on a Dask cluster instead of ``jobs`` local
    processes (the stacks' paths must be readable from the workers)."""
    if scheduler is not None:
        require_scheduler_support(scheduler)
    cfg = read_config(config) if config is not None else None
    by_kind = kind_settings(settings=settings, config=cfg, linker=linker)
    m = read_manifest(manifest)
    with OutDir(out, force=force, command="analyze") as outp:
        return _analyze(m, manifest, outp, Path(out), jobs=jobs, by_kind=by_kind, config=cfg,
                        scheduler=scheduler)


def _confocal_pair(top: dict, bottom: dict):
    """One confocal pair's matched contact areas and their outlines (one task of :func:`_run_tasks`)."""
    lines: list = []
    pairs = contact_table(top["path"], bottom["path"], pixel_size_um=_opt(top["pixel_size_um"]),
                          outlines_out=lines, channel=top.get("channel"), channel_bottom=bottom.get("channel"))
    return pairs, lines[0]


def _run_tasks(tasks: list, *, what: str, jobs: int, scheduler) -> list:
    """The per-file work, ``(function, args)`` each (a DIC stack, a confocal pair), results in the
    order of ``tasks``: here, on ``jobs`` processes, or on a Dask cluster; a progress bar says
    where (``what``: the tasks in words, for the log). The stacks and the pairs share one pool, so
    that neither waits for the other's end."""
    if scheduler is not None and tasks:
        client, own = _dask_client(scheduler)
        from distributed import as_completed as dask_completed

        where = f"on the Dask cluster {client.scheduler_info().get('address', scheduler)}"
        log.info("analyze: %s %s", what, where)
        try:
            futs = [client.submit(fn, *args, pure=False) for fn, args in tasks]
            index = {f.key: i for i, f in enumerate(futs)}
            results: list = [None] * len(tasks)
            for fut in progress(dask_completed(futs), total=len(futs), desc=f"files {where}"):
                results[index[fut.key]] = fut.result()
            return results
        finally:
            if own:
                client.close()
    n = jobs if jobs > 1 and len(tasks) > 1 else 1
    where = f"on {n} process(es)"
    log.info("analyze: %s %s", what, where)
    if n > 1:
        with process_pool(n) as ex:  # the first file that fails stops the others
            futs = [ex.submit(fn, *args) for fn, args in tasks]
            for f in progress(as_completed(futs), total=len(futs), desc=f"files {where}"):
                f.result()  # the first file that fails raises here
            return [f.result() for f in futs]
    return [fn(*args) for fn, args in progress(tasks, total=len(tasks), desc=f"files {where}")]


def _analyze(m: pd.DataFrame, manifest, outp: Path, final: Path, *, jobs: int, by_kind: dict,
             config: dict | None, scheduler) -> dict:
    cond_cols = ["day", "chamber_height_um", "bottom_coating", "chamber_length_um"]
    tracked = m[m["kind"].isin(TRACKED_KINDS)]
    for i, r in tracked.iterrows():
        margin = by_kind[r["kind"]].end_margin_um
        if r["chamber_length_um"] <= 2 * margin:
            raise CellwetError(f"manifest {manifest}, row {i + 2}: chamber_length_um = "
                               f"{r['chamber_length_um']:g} is not longer than twice the "
                               f"{margin:g} um end margin the analysis excludes")
    # each row with where it is in the manifest, named in the refusals of its z choice
    dic_rows = [dict(r, manifest_row=f"manifest {manifest}, row {i + 2}") for i, r in
                zip(tracked.index, tracked.to_dict("records"))]
    row_settings = [_row_settings(r, by_kind) for r in dic_rows]
    for seg in {(s.segmenter, s.cellpose_model) for s in row_settings if s.segmenter == CELLPOSE}:
        checked_segmenter(*seg)  # the package and the weights, before any stack is read
    # confocal pairs: same day and sample (checked before any file is read)
    conf = m[m["kind"].isin(["confocal_top", "confocal_bottom"])]
    pair_rows = []
    for (day, sample), g in conf.groupby(["day", "sample"], sort=True):
        tops, bots = g[g.kind == "confocal_top"], g[g.kind == "confocal_bottom"]
        if len(tops) != 1 or len(bots) != 1:
            raise CellwetError(f"manifest {manifest}: day {day} sample {sample!r} needs exactly one "
                               f"confocal_top and one confocal_bottom row, found {len(tops)} and {len(bots)}")
        pair_rows.append((day, sample, tops.iloc[0].to_dict(), bots.iloc[0].to_dict()))
    all_tracks, all_cells, infos, all_outlines = [], [], [], []
    results = _run_tasks([(_analyze_dic_row, (r, s)) for r, s in zip(dic_rows, row_settings)]
                         + [(_confocal_pair, (rt, rb)) for _, _, rt, rb in pair_rows],
                         what=f"{len(dic_rows)} stack(s) and {len(pair_rows)} confocal pair(s)",
                         jobs=jobs, scheduler=scheduler)
    for row, (tracks, seg, cells, info) in zip(dic_rows, results):
        meta = {c: row[c] for c in cond_cols}
        infos.append(info)
        if len(seg):
            all_tracks.append(seg.assign(file=Path(row["path"]).name, **meta))
        if len(cells):
            all_cells.append(cells.assign(file=Path(row["path"]).name, source=row["kind"], **meta))
    for (day, sample, rt, _), (pairs, lines) in zip(pair_rows, results[len(dic_rows):]):
        all_outlines.append(lines.assign(day=day, sample=sample, file=Path(rt["path"]).name))
        cells = average_over_time_points(pairs)
        if len(cells):
            all_cells.append(cells.assign(file=Path(rt["path"]).name, source="confocal",
                                          **{c: rt[c] for c in cond_cols}))
    zrows = []
    for _, r in m[m["kind"] == "zstack"].iterrows():
        with open_stack(r["path"], pixel_size_um=_opt(r["pixel_size_um"]), require_pixel=False,
                        sequence_axis="Z", channel=r.get("channel"), series=r.get("series")) as st:
            if st.n_frames > 1:
                raise CellwetError(f"{r['path']}: a zstack row holds {st.n_frames} time points "
                                   f"(axes {st.axes}); expected one z-stack")
            zs = np.stack([checked_frame(st, 0, z) for z in range(st.n_slices)])
        prof = contact_mod.z_profile(zs)
        step = st.z_step_um or np.nan
        zrows.append(prof.assign(z_um=prof["z_index"] * step, file=Path(r["path"]).name,
                                 **{c: r[c] for c in cond_cols}))
    cells = pd.concat(all_cells, ignore_index=True) if all_cells else pd.DataFrame(columns=cond_cols)
    if "vx_um_per_s" not in cells:
        cells["vx_um_per_s"] = np.nan
    if "area_ratio_bottom_over_top" not in cells:
        cells["area_ratio_bottom_over_top"] = np.nan
    # a frame of cells without speeds (confocal) or without ratios (DIC) leaves object columns
    # after the concat; the statistics need numbers (NaN where a cell has none)
    for c in ("vx_um_per_s", "area_ratio_bottom_over_top"):
        cells[c] = pd.to_numeric(cells[c], errors="coerce").astype(float)
    tracks = pd.concat(all_tracks, ignore_index=True) if all_tracks else pd.DataFrame()
    conditions = stats.summarize_conditions(cells)
    days = stats.summarize_days(cells[cells["vx_um_per_s"].notna()])
    comparisons = stats.compare_conditions(cells)
    write_csv(outp / "cells.csv", cells)
    write_csv(outp / "tracks.csv", tracks)
    write_csv(outp / "conditions.csv", conditions)
    write_csv(outp / "days.csv", days)
    write_csv(outp / "stats.csv", comparisons)
    if zrows:
        write_csv(outp / "zprofiles.csv", pd.concat(zrows, ignore_index=True))
    if all_outlines:
        write_csv(outp / "outlines.csv", pd.concat(all_outlines, ignore_index=True))
    used = sorted(set(m["kind"]) & set(TRACKED_KINDS))
    inputs = [manifest] + list(m["path"]) + [p for p in m["masks"] if p]
    inputs += [Path(s.segmenter) / MODEL_FILE for s in row_settings if s.segmenter not in (CLASSICAL, CELLPOSE)]
    inputs += [s.cellpose_model for s in row_settings if s.segmenter == CELLPOSE]
    if config is not None:
        inputs.append(config["path"])
    run_info = provenance(command="analyze", manifest=str(Path(manifest).resolve()),
                          settings=settings_record(by_kind["dic"] if "dic" in used or not used else by_kind[used[0]]),
                          settings_by_kind={k: settings_record(by_kind[k]) for k in used},
                          config=None if config is None else dict(path=config["path"], sha256=config["sha256"]),
                          contact=dict(footprint_edge=contact_mod.DEFAULT_FOOTPRINT_EDGE),
                          scheduler=None if scheduler is None else str(scheduler),
                          inputs=infos, **run_record(inputs))
    write_json(outp / "run.json", run_info)
    report = write_report(outp, cells=cells, conditions=conditions, comparisons=comparisons,
                          tracks=tracks, manifest=m, settings=run_info["settings"],
                          zprofiles=pd.concat(zrows, ignore_index=True) if zrows else None)
    return dict(n_cells=int(cells["vx_um_per_s"].notna().sum() + cells["area_ratio_bottom_over_top"].notna().sum()),
                n_conditions=len(conditions), report=str(final / Path(report).name))


class AnalyzeResult(NamedTuple):
    """What :func:`analyze` returns: cells.csv, conditions.csv, days.csv, stats.csv and the filtered
    tracks.csv of ``cellwet analyze``."""

    cells: pd.DataFrame
    conditions: pd.DataFrame
    days: pd.DataFrame
    stats: pd.DataFrame
    tracks: pd.DataFrame


def analyze(manifest, *, config=None, linker: str | None = None, jobs: int = 1, scheduler=None, out=None,
            force: bool = False) -> AnalyzeResult:
    """Analyse a whole experiment from its manifest: ``cellwet analyze`` as a call.

    Parameters
    ----------
    manifest : str or Path
        The manifest CSV (one row per image file; docs/outputs.md, "The manifest").
    config : str or Path, optional
        An analysis configuration (TOML: per kind the modality, segmenter, cell diameter, linking,
        filters and lag; docs/analysis.md, "Configuring an experiment").
    linker : {"trackpy", "laptrack"}, optional
        Replace every kind's linker.
    jobs : int
        Local processes for the per-file work (default 1).
    scheduler : str or distributed.Client, optional
        A Dask scheduler (``tcp://HOST:PORT``) to run the per-file work on instead.
    out : str or Path, optional
        A folder to write everything ``cellwet analyze`` writes (the tables, run.json, report.md and
        its figures). Without it the command runs in a temporary folder that is removed before the
        call returns, so nothing is left behind.

    Returns
    -------
    AnalyzeResult
        ``cells`` (cells.csv: one row per cell, V_x or contact ratios, with its day and condition),
        ``conditions`` (conditions.csv: one row per height x coating x chamber length), ``days``
        (days.csv), ``stats`` (stats.csv: one row per pair of conditions and quantity) and
        ``tracks`` (tracks.csv: the filtered track segments).

    Examples
    --------
    >>> from cellwet.workflows.analyze import analyze
    >>> res = analyze("synthetic_data/manifest.csv", jobs=2)  # doctest: +SKIP
    >>> res.conditions[["chamber_height_um", "bottom_coating", "mean_vx_um_per_s"]]  # doctest: +SKIP
    """
    def run(folder: Path) -> AnalyzeResult:
        analyze_manifest(str(manifest), out=str(folder), force=force, jobs=jobs,
                                  config=None if config is None else str(config), linker=linker,
                                  scheduler=scheduler)
        return AnalyzeResult(*(read_csv_or_empty(folder / f"{name}.csv") for name in AnalyzeResult._fields))

    if out is not None:
        return run(Path(out))
    with tempfile.TemporaryDirectory(prefix="cellwet-analyze-") as tmp:
        return run(Path(tmp) / "out")
