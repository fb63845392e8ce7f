"""``cellwet synth --from-run RUN_DIR``: what one simulation would look like under the microscope.

A ``cellwet simulate`` output folder (``summary.json`` + ``fields.npz``) is reduced to a
:class:`~cellwet.synth.model_stage.ModelCondition` (speed, contact lengths, H_eff, and the
cross-section from the final phi) and rendered by the synthetic experiment's renderer
(:mod:`cellwet.synth.experiment`; its 2D-to-3D assumptions: docs/synthetic-experiment.md): a
short DIC movie of a few such cells crawling up +x in a 70 um wide field, a confocal pair
(bottom and top contact) and a z-stack of one cell. A one-substrate run has no top face: no
``confocal_top`` is written (there is no top contact to image), the bottom contact is, and the
z-stack goes up to the cell's top. A face without contact (the cell left it) gives no pair either.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis.io import write_ome_tiff
from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.synth.experiment import (SynthConfig, confocal_layout, model_thickness_map, render_dic,
                                      render_footprints, simulate_tracks, zstack_image, centred_factors,
                                      draw_granules)
from cellwet.synth.model_stage import ModelCondition, condition_from_summary


def read_run(run_dir: str | Path) -> ModelCondition:
    """The model condition of a ``cellwet simulate`` folder (``summary.json`` and ``fields.npz``)."""
    from cellwet.sim import observables as obs

    d = Path(run_dir)
    s_path, f_path = d / "summary.json", d / "fields.npz"
    for p in (s_path, f_path):
        if not p.is_file():
            raise CellwetError(f"--from-run {d}: no {p.name} (expected a `cellwet simulate` output folder)")
    try:
        summary = json.loads(s_path.read_text(encoding="utf-8"))
        with np.load(f_path) as z:
            phi, x, y = z["phi"], z["x_um"], z["y_um"]
            offset = float(z["face_offset_um"]) if "face_offset_um" in z else 0.0
    except (OSError, ValueError, KeyError) as exc:
        raise CellwetError(f"--from-run {d}: cannot read summary.json / fields.npz "
                           f"({type(exc).__name__}: {exc})") from None
    if not {"params", "numerics", "speed_um_per_s", "contact_length_bottom_um"} <= set(summary):
        raise CellwetError(f"--from-run {s_path}: not a `cellwet simulate` summary (no params/speed)")
    grid = SimpleNamespace(dx=float(x[1] - x[0]), ny=len(y), y=np.asarray(y))
    outline = obs.outline(np.asarray(phi), grid)
    try:
        label = f"{float(summary['params']['adhesion_pN']):g}pN"
        return condition_from_summary(summary, bottom_coating=label, cache_key=str(summary.get("scene", "")),
                                      outline_um=outline, face_offset_um=offset)
    except (KeyError, TypeError, ValueError) as exc:  # a value missing or null (NaN is written as null)
        raise CellwetError(f"--from-run {s_path}: {type(exc).__name__} {exc} in the summary (expected a "
                           "finished `cellwet simulate` run with its speed, contacts, params and numerics)") from None


def write_from_run(run_dir: str | Path, out: str | Path, *, seed: int = 0, n_cells: int = 6,
                   n_frames: int = 21, frame_interval_s: float = 15.0, force: bool = False) -> dict:
    """Render a run as a short synthetic DIC movie, a confocal pair and a z-stack in ``out``
    (a chamber run: ``manifest.csv`` too; ``truth/`` with the model values and tracks)."""
    m = read_run(run_dir)
    if not (np.isfinite(m.speed_um_per_s) and m.speed_um_per_s > 0):
        raise CellwetError(f"--from-run {run_dir}: the run's speed is {m.speed_um_per_s} um/s; the "
                           "renderer moves cells up +x and needs a positive speed")
    cfg = SynthConfig(heights_um=(m.chamber_height_um or 0.0,), coatings=(m.bottom_coating,),
                      lengths_um=(120.0,), days=1, cells_per_chamber=n_cells, n_frames=n_frames,
                      frame_interval_s=frame_interval_s, confocal_cells=3, confocal_time_points=1)
    rng = np.random.default_rng(seed)
    with OutDir(out, force=force, command="synth --from-run") as outp:
        return _write(outp, cfg, m, rng, run_dir=str(run_dir), seed=seed)


def _write(outp: Path, cfg: SynthConfig, m: ModelCondition, rng, *, run_dir: str, seed: int) -> dict:
    (outp / "images").mkdir(exist_ok=True)
    (outp / "truth").mkdir(exist_ok=True)
    px, L = cfg.pixel_size_um, cfg.lengths_um[0]
    h = m.chamber_height_um
    meta = dict(day=1, chamber_height_um=h if h is not None else np.nan, bottom_coating=m.bottom_coating)
    tr = simulate_tracks(cfg, speed_um_per_s=m.speed_um_per_s, length_um=L, rng=rng, day_factor=1.0)
    nx, ny = int(np.ceil((L + 2 * cfg.margin_um) / px)), int(np.ceil(cfg.chamber_width_um / px))
    widths = cfg.cell_width_um * centred_factors(cfg.cells_per_chamber, cfg.width_cv, 0.5, rng)
    gran = draw_granules(m, cfg, widths, rng)
    bg = np.ones((ny, nx))
    frames = [render_dic(model_thickness_map((ny, nx), tr[tr.frame == t], pixel_size_um=px,
                                             origin_um=(-cfg.margin_um, 0.0), model=m, widths_um=widths,
                                             delta_n=cfg.delta_n, granules=gran)[0],
                         rng=rng, pixel_size_um=px, background=bg)
              for t in range(cfg.n_frames)]
    write_ome_tiff(outp / "images" / "dic.ome.tif", np.stack(frames), axes="TYX", pixel_size_um=px,
                   frame_interval_s=cfg.frame_interval_s)
    manifest = [dict(path="images/dic.ome.tif", kind="dic", chamber_length_um=L, chamber_x0_um=cfg.margin_um,
                     sample="", **meta)]
    written = ["dic.ome.tif"]
    faces = [("confocal_bottom", m.contact_length_bottom_um)]
    if m.contact_length_top_um is not None:
        faces.insert(0, ("confocal_top", m.contact_length_top_um))
    if cfg.image_missing_contacts or all(ln > 0 for _, ln in faces):  # a face without contact shows no cell
        pos, size = confocal_layout(m, cfg, cfg.confocal_cells, rng)
        ang = rng.normal(0, 0.3, cfg.confocal_cells)
        for kind, ln in faces:
            img = render_footprints(size, [(p[0], p[1], ln, cfg.cell_width_um, g) for p, g in zip(pos, ang)],
                                    pixel_size_um=cfg.confocal_pixel_um, rng=rng)
            write_ome_tiff(outp / "images" / f"{kind}.ome.tif", img[None], axes="TYX",
                           pixel_size_um=cfg.confocal_pixel_um, frame_interval_s=2.0)
            if len(faces) == 2:  # a pair for `cellwet analyze`
                manifest.append(dict(path=f"images/{kind}.ome.tif", kind=kind, chamber_length_um=np.nan,
                                     chamber_x0_um=0.0, sample="run", **meta))
            written.append(f"{kind}.ome.tif")
    stack, lengths = zstack_image(m, cfg, rng, pixel_size_um=0.25, z_step_um=0.5)
    write_ome_tiff(outp / "images" / "zstack.ome.tif", stack, axes="ZYX", pixel_size_um=0.25, z_step_um=0.5)
    manifest.append(dict(path="images/zstack.ome.tif", kind="zstack", chamber_length_um=np.nan,
                         chamber_x0_um=0.0, sample="", **meta))
    written.append("zstack.ome.tif")
    if h is not None:  # a manifest needs a chamber height; one substrate: `cellwet track` the movie
        write_csv(outp / "manifest.csv", pd.DataFrame(manifest).assign(pixel_size_um="", frame_interval_s=""))
    write_csv(outp / "truth" / "tracks.csv", tr.assign(x_image_um=tr.x_um + cfg.margin_um))
    note = ("one substrate: no top face, so no confocal_top image (there is no top contact) and no "
            "manifest (it needs a chamber height; `cellwet track images/dic.ome.tif` tracks the movie); "
            "the z-stack goes up to the cell's top" if h is None else
            "chamber: confocal top and bottom contacts" if all(ln > 0 for _, ln in faces) else
            "chamber: confocal top and bottom, a face without contact (the cell left it) shows no cell"
            if len(written) == 4 else "chamber: a face without contact (the cell left it), so no confocal pair")
    write_json(outp / "truth" / "model.json", provenance(command="synth --from-run", run=run_dir, seed=seed,
                                                         model={**asdict(replace(m, thickness_um=(),
                                                                                 section_length_um=()))},
                                                         zstack_section_length_um=[round(float(v), 2) for v in lengths],
                                                         note=note))
    return dict(files=written, model=m, note=note)
