"""``cellwet analyze``: a whole experiment from its manifest. The per-file tables of
:mod:`cellwet.analysis.pipeline`, gathered into cells, conditions and days, the statistics of
:mod:`cellwet.stats` and the report of :mod:`cellwet.report.experiment`."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError, stats
from cellwet.analysis import contact as contact_mod
from cellwet.analysis.io import open_stack
from cellwet.analysis.pipeline import (TrackSettings, average_over_time_points, checked_frame, contact_table,
                                       filter_and_measure, read_manifest, track_file)
from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.report.experiment import write_report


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
                              masks=row.get("masks"))
    seg, cells = filter_and_measure(tracks, settings=settings, frame_interval_s=info["frame_interval_s"],
                                    chamber_x0_um=_opt(row.get("chamber_x0_um")) or 0.0,
                                    chamber_length_um=_opt(row["chamber_length_um"]))
    return tracks, seg, cells, info


def analyze_manifest(manifest: str, *, out: str, force: bool = False, jobs: int = 1,
                     settings: TrackSettings | None = None) -> dict:
    """``cellwet analyze``: cells.csv, conditions.csv, days.csv, stats.csv, report.md + figures."""
    settings = settings or TrackSettings()
    m = read_manifest(manifest)
    with OutDir(out, force=force, command="analyze") as outp:
        return _analyze(m, manifest, outp, Path(out), jobs=jobs, settings=settings)


def _analyze(m: pd.DataFrame, manifest, outp: Path, final: Path, *, jobs: int,
             settings: TrackSettings) -> dict:
    cond_cols = ["day", "chamber_height_um", "bottom_coating", "chamber_length_um"]
    short = m[(m["kind"] == "dic") & (m["chamber_length_um"] <= 2 * settings.end_margin_um)]
    if len(short):
        i = short.index[0]
        raise CellwetError(f"manifest {manifest}, row {i + 2}: chamber_length_um = "
                           f"{short['chamber_length_um'].iloc[0]:g} is not longer than twice the "
                           f"{settings.end_margin_um:g} um end margin the analysis excludes")
    dic_rows = m[m["kind"] == "dic"].to_dict("records")
    all_tracks, all_cells, infos, all_outlines = [], [], [], []
    if jobs > 1 and len(dic_rows) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            results = list(ex.map(_analyze_dic_row, dic_rows, [settings] * len(dic_rows)))
    else:
        results = [_analyze_dic_row(r, settings) for r in dic_rows]
    for row, (tracks, seg, cells, info) in zip(dic_rows, results):
        meta = {c: row[c] for c in cond_cols}
        infos.append(info)
        if len(seg):
            all_tracks.append(seg.assign(file=Path(row["path"]).name, **meta))
        if len(cells):
            all_cells.append(cells.assign(file=Path(row["path"]).name, source="dic", **meta))
    # confocal pairs: same day and sample
    conf = m[m["kind"].isin(["confocal_top", "confocal_bottom"])]
    for (day, sample), g in conf.groupby(["day", "sample"], sort=True):
        tops, bots = g[g.kind == "confocal_top"], g[g.kind == "confocal_bottom"]
        if len(tops) != 1 or len(bots) != 1:
            raise CellwetError(f"manifest {manifest}: day {day} sample {sample!r} needs exactly one "
                               f"confocal_top and one confocal_bottom row, found {len(tops)} and {len(bots)}")
        rt, rb = tops.iloc[0], bots.iloc[0]
        lines: list = []
        pairs = contact_table(rt["path"], rb["path"], pixel_size_um=_opt(rt["pixel_size_um"]),
                              outlines_out=lines, channel=rt.get("channel"),
                              channel_bottom=rb.get("channel"))
        all_outlines.append(lines[0].assign(day=day, sample=sample, file=Path(rt["path"]).name))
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
    run_info = provenance(command="analyze", manifest=str(Path(manifest).resolve()),
                          settings=asdict(settings), inputs=infos)
    write_json(outp / "run.json", run_info)
    report = write_report(outp, cells=cells, conditions=conditions, comparisons=comparisons,
                          tracks=tracks, manifest=m, settings=asdict(settings),
                          zprofiles=pd.concat(zrows, ignore_index=True) if zrows else None)
    return dict(n_cells=int(cells["vx_um_per_s"].notna().sum() + cells["area_ratio_bottom_over_top"].notna().sum()),
                n_conditions=len(conditions), report=str(final / Path(report).name))
