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
from cellwet.synth.model_stage import ModelCondition, condition_from_summary, face_heights


_NUM, _NUM_OR_NULL = "a number", "a number or null"
# what a `cellwet simulate` summary must hold, with its type (a chamber run: contact_length_top_um a number)
_SUMMARY_KEYS = {"speed_um_per_s": _NUM, "contact_length_bottom_um": _NUM, "contact_length_top_um": _NUM_OR_NULL,
                 "effective_height_um": _NUM, "cell_length_um": _NUM, "sim_time_s": _NUM, "speed_window_s": _NUM,
                 "shape_window_s": _NUM, "steady": bool, "stop_reason": str, "params": dict, "numerics": dict}
_PARAMS_KEYS = {"adhesion_pN": _NUM, "chamber_height_um": _NUM_OR_NULL}
_NUMERICS_KEYS = {"nx": int, "ny": int, "domain_x_um": _NUM, "domain_y_um": _NUM, "substrate_thickness_um": _NUM,
                  "dt_s": _NUM, "sample_every_s": _NUM}
_TS_COLUMNS = ["t_s", "x_c_um", "effective_height_um", "cell_length_um", "contact_length_bottom_um"]
_RTOL = 1e-6  # the summary's numbers recomputed from the run's own samples: the same floats, to round-off


def _typed(v, want) -> bool:
    if want in (_NUM, _NUM_OR_NULL):
        return (v is None and want == _NUM_OR_NULL) or (
            isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v)))
    if want is int:
        return isinstance(v, int) and not isinstance(v, bool) and v > 0
    return isinstance(v, want)


def _check_keys(d: dict, schema: dict, where: str, path: Path) -> None:
    for k, want in schema.items():
        name = f"{where}{k}"
        if k not in d:
            raise CellwetError(f"--from-run {path}: no key {name} (expected a `cellwet simulate` summary)")
        if not _typed(d[k], want):
            what = want if isinstance(want, str) else {int: "a positive integer", bool: "true or false",
                                                         str: "a string", dict: "an object"}[want]
            raise CellwetError(f"--from-run {path}: key {name} is {json.dumps(d[k])[:40]} (expected {what})")


def _read_fields(f_path: Path) -> dict:
    """The arrays of a fields.npz; an unreadable or truncated file is one line naming it."""
    import zipfile
    import zlib

    need = ("phi", "chi", "x_um", "y_um", "t_s")
    try:
        with open(f_path, "rb") as fh, np.load(fh) as z:  # the file closed even when numpy fails
            missing = [k for k in need if k not in z.files]
            if missing:
                raise CellwetError(f"--from-run {f_path}: no array {missing[0]!r} (expected the fields.npz "
                                   "of a `cellwet simulate` run)")
            out = {k: np.asarray(z[k], dtype=np.float64) for k in need}
            out["face_offset_um"] = float(z["face_offset_um"]) if "face_offset_um" in z.files else 0.0
    except CellwetError:
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CellwetError(f"--from-run {f_path}: not a readable fields.npz (truncated or damaged? "
                           f"{type(exc).__name__}{': ' + msg if msg else ''})") from None
    if out["phi"].ndim != 2 or out["chi"].shape != out["phi"].shape:
        raise CellwetError(f"--from-run {f_path}: phi {out['phi'].shape} and chi {out['chi'].shape} are not "
                           "two ny x nx fields of one grid")
    for k in ("phi", "chi", "x_um", "y_um"):
        if not np.all(np.isfinite(out[k])):
            raise CellwetError(f"--from-run {f_path}: array {k!r} holds non-finite values")
    return out


def _close(a: float, b: float, *, rtol: float = _RTOL, atol: float = 1e-9) -> bool:
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def _check_grid(summary: dict, z: dict, s_path: Path, f_path: Path) -> None:
    """The box of the summary's numerics against the fields' grid."""
    n = summary["numerics"]
    ny, nx = z["phi"].shape
    x, y = z["x_um"], z["y_um"]
    for key, have in (("nx", nx), ("ny", ny)):
        if n[key] != have:
            raise CellwetError(f"--from-run {s_path}: numerics.{key} = {n[key]} but the fields in {f_path} "
                               f"are {ny} x {nx} (ny x nx)")
    lx, ly = float(n["domain_x_um"]), float(n["domain_y_um"])
    if x.shape != (nx,) or not _close(float(x[0]), 0.0, atol=1e-6) or not _close(float(x[1] - x[0]), lx / nx):
        raise CellwetError(f"--from-run {s_path}: numerics.domain_x_um = {lx:g} um but the grid x_um in {f_path} "
                           f"is {x.size} points {float(x[1] - x[0]) if x.size > 1 else 0:g} um apart "
                           f"({float(x[1] - x[0]) * x.size if x.size > 1 else 0:g} um)")
    span_ok = y.shape == (ny,) and bool(np.all(np.diff(y) > 0)) and y[0] >= -1e-9 and y[-1] < ly \
        and abs((y[-1] - y[0]) - ly * (ny - 1) / ny) <= 2 * ly / ny
    if not span_ok:
        raise CellwetError(f"--from-run {s_path}: numerics.domain_y_um = {ly:g} um but the grid y_um in {f_path} "
                           f"runs from {float(y[0]):g} to {float(y[-1]):g} um over {y.size} rows")
    t_f, t_s = float(z["t_s"]), float(summary["sim_time_s"])
    if not _close(t_f, t_s, atol=1e-6):
        raise CellwetError(f"--from-run {s_path}: sim_time_s = {t_s:g} s but {f_path} holds the fields at "
                           f"t = {t_f:g} s")


def _substrate_faces(chi: np.ndarray, y: np.ndarray, ly: float) -> tuple[float, float] | None:
    """(bottom face, gap above it) of the fields' substrate: where the row mean of chi falls
    through 1/2 going up (leaving a slab) and where it rises through 1/2 again (periodic in y)."""
    c = chi.mean(axis=1)
    yy, cc = np.r_[y, y[0] + ly], np.r_[c, c[0]]
    down, up = [], []
    for j in range(len(y)):
        a, b = cc[j] - 0.5, cc[j + 1] - 0.5
        if a * b < 0 or (a == 0 and b != 0):
            yc = yy[j] + (yy[j + 1] - yy[j]) * a / (a - b)
            (down if a > b else up).append(yc % ly)
    if len(down) != 1 or len(up) != 1:
        return None
    return down[0], (up[0] - down[0]) % ly


def _check_faces(summary: dict, z: dict, s_path: Path, f_path: Path) -> tuple[float, float | None]:
    """The faces the summary's params and numerics put the substrate at, against the fields' chi."""
    p, n = summary["params"], summary["numerics"]
    h = p["chamber_height_um"]
    if h is not None and not (h > 0 and _typed(p.get("adhesion_top_pN"), _NUM)):
        raise CellwetError(f"--from-run {s_path}: a chamber (params.chamber_height_um = {h}) needs a positive "
                           f"height and a number params.adhesion_top_pN (got {json.dumps(p.get('adhesion_top_pN'))})")
    if (h is None) != (summary["contact_length_top_um"] is None):
        raise CellwetError(f"--from-run {s_path}: params.chamber_height_um is {json.dumps(h)} but "
                           f"contact_length_top_um is {json.dumps(summary['contact_length_top_um'])} (a chamber "
                           "has a top contact length, one substrate none)")
    off = n.get("face_offset_um")
    if off is not None and not _typed(off, _NUM):
        raise CellwetError(f"--from-run {s_path}: key numerics.face_offset_um is {json.dumps(off)[:40]} "
                           "(expected a number)")
    ly = float(n["domain_y_um"])
    bottom, top = face_heights(p, n, z["face_offset_um"])
    found = _substrate_faces(z["chi"], z["y_um"], ly)
    if found is None:
        raise CellwetError(f"--from-run {f_path}: its substrate field chi has no single gap between faces "
                           "(expected the fields of a `cellwet simulate` run)")
    b_meas, gap = found
    tol = 0.5 * float(np.diff(np.r_[z["y_um"], z["y_um"][0] + ly]).max()) + 0.05
    if h is not None and abs(gap - h) > 2 * tol:
        raise CellwetError(f"--from-run {s_path}: params.chamber_height_um = {h:g} um but the substrate (chi) "
                           f"in {f_path} has its faces {gap:.2f} um apart")
    if h is None and abs(gap - (ly - float(n["substrate_thickness_um"]))) > 2 * tol:
        raise CellwetError(f"--from-run {s_path}: params.chamber_height_um = null (one substrate) but the "
                           f"substrate (chi) in {f_path} has two faces {gap:.2f} um apart (a chamber)")
    d = abs((b_meas - bottom + 0.5 * ly) % ly - 0.5 * ly)
    if d > tol:
        raise CellwetError(f"--from-run {s_path}: numerics (domain_y_um {ly:g}, substrate_thickness_um "
                           f"{n['substrate_thickness_um']:g}, face_offset_um {off or 0:g}) put the bottom face at "
                           f"y = {bottom:.2f} um but the substrate (chi) in {f_path} has it at {b_meas:.2f} um")
    return bottom, top


def _read_timeseries(t_path: Path, top: bool) -> pd.DataFrame:
    from cellwet.outputs import read_table

    cols = _TS_COLUMNS + (["contact_length_top_um"] if top else [])
    ts = read_table(t_path, what="--from-run", required=cols)
    for c in cols:
        v = pd.to_numeric(ts[c], errors="coerce")
        if not np.all(np.isfinite(v)):
            raise CellwetError(f"--from-run {t_path}: column {c} holds empty or non-numeric values")
        ts[c] = v.astype(float)
    if len(ts) < 2 or not np.all(np.diff(ts.t_s.to_numpy()) > 0):
        raise CellwetError(f"--from-run {t_path}: expected two or more samples at increasing t_s")
    return ts


def _check_timeseries(summary: dict, ts: pd.DataFrame, z: dict, faces, s_path: Path, t_path: Path,
                      f_path: Path) -> None:
    """The summary's speed against the x_c slope of its window, its shape numbers against the
    window's sample means (a face sweep, a limit cycle) or the final fields."""
    from cellwet.sim import observables as obs

    n = summary["numerics"]
    t, w = float(summary["sim_time_s"]), float(summary["speed_window_s"])
    tt, xc = ts.t_s.to_numpy(), ts.x_c_um.to_numpy()
    step = float(n["sample_every_s"]) + float(n["dt_s"]) + 1e-6
    if not (t - step <= tt[-1] <= t + 1e-6):
        raise CellwetError(f"--from-run {t_path}: the samples end at t = {tt[-1]:g} s but {s_path} says "
                           f"sim_time_s = {t:g} s (not this run's time series?)")
    i0, i1 = int(np.argmin(np.abs(tt - (t - w)))), int(np.argmin(np.abs(tt - t)))
    v = (xc[i1] - xc[i0]) / (tt[i1] - tt[i0]) if tt[i1] > tt[i0] else float("nan")
    s_v = float(summary["speed_um_per_s"])
    if not _close(v, s_v):
        raise CellwetError(f"--from-run {s_path}: speed_um_per_s = {s_v:.6g} um/s but {t_path} gives "
                           f"{v:.6g} um/s (x_c_um from t = {tt[i0]:g} to {tt[i1]:g} s, speed_window_s = {w:g} s)")
    keys = ["contact_length_bottom_um", "effective_height_um", "cell_length_um"] + (
        ["contact_length_top_um"] if faces[1] is not None else [])
    sw = float(summary["shape_window_s"])
    if sw > 0:  # means over the window's samples
        win = ts[ts.t_s > t - sw + 1e-9]
        have = {k: float(win[k].mean()) if len(win) else float("nan") for k in keys}
        src, rtol, atol = f"{t_path} (the mean of the {len(win)} samples of shape_window_s = {sw:g} s)", _RTOL, 1e-9
    else:  # the final state's, from its fields (the face row interpolated as the run did, within 1%)
        y, ly = z["y_um"], float(n["domain_y_um"])
        ny = len(y)
        g = SimpleNamespace(dx=float(z["x_um"][1] - z["x_um"][0]), ny=ny, y=y,
                            y_index=lambda yy: float(np.interp(yy % ly, np.r_[y, ly], np.arange(ny + 1.0))),
                            row_sums=lambda a: (a * np.diff(np.r_[y, ly])[:, None]).sum(axis=0))
        phi, chi = z["phi"], z["chi"]
        have = {"contact_length_bottom_um": obs.contact_length(phi, g, faces[0]),
                "effective_height_um": obs.effective_height(phi, g, chi),
                "cell_length_um": obs.cell_length(phi, g, chi)}
        if faces[1] is not None:
            have["contact_length_top_um"] = obs.contact_length(phi, g, faces[1])
        src, rtol, atol = f"{f_path} (the final phi)", 0.02, 0.1
    for k in keys:
        if not _close(have[k], float(summary[k]), rtol=rtol, atol=atol):
            raise CellwetError(f"--from-run {s_path}: {k} = {float(summary[k]):.4g} um but {src} gives "
                               f"{have[k]:.4g} um")


def read_run(run_dir: str | Path) -> ModelCondition:
    """The model condition of a ``cellwet simulate`` folder (``summary.json``, ``fields.npz`` and
    ``timeseries.csv``). What the summary says is checked against the run's own files before it is
    rendered: its keys and their types, its box (``numerics``) against the fields' grid, the
    chamber height and faces against the fields' substrate, its speed against the x_c slope of its
    window in the time series, and its contact lengths, H_eff and length against the window's
    samples or the final fields. A disagreement is one line naming the file, the key and both values."""
    from cellwet.sim import observables as obs

    d = Path(run_dir)
    s_path, f_path, t_path = d / "summary.json", d / "fields.npz", d / "timeseries.csv"
    for p in (s_path, f_path, t_path):
        if not p.is_file():
            raise CellwetError(f"--from-run {d}: no {p.name} (expected a `cellwet simulate` output folder)")
    try:
        summary = json.loads(s_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CellwetError(f"--from-run {s_path}: not a readable JSON summary ({type(exc).__name__})") from None
    if not isinstance(summary, dict) or not {"params", "numerics", "speed_um_per_s"} <= set(summary):
        raise CellwetError(f"--from-run {s_path}: not a `cellwet simulate` summary (no params/speed)")
    _check_keys(summary, _SUMMARY_KEYS, "", s_path)
    _check_keys(summary["params"], _PARAMS_KEYS, "params.", s_path)
    _check_keys(summary["numerics"], _NUMERICS_KEYS, "numerics.", s_path)
    z = _read_fields(f_path)
    _check_grid(summary, z, s_path, f_path)
    faces = _check_faces(summary, z, s_path, f_path)
    ts = _read_timeseries(t_path, faces[1] is not None)
    _check_timeseries(summary, ts, z, faces, s_path, t_path, f_path)
    x, y = z["x_um"], z["y_um"]
    grid = SimpleNamespace(dx=float(x[1] - x[0]), ny=len(y), y=np.asarray(y))
    outline = obs.outline(z["phi"], grid)
    try:
        label = f"{float(summary['params']['adhesion_pN']):g}pN"
        return condition_from_summary(summary, bottom_coating=label, cache_key=str(summary.get("scene", "")),
                                      outline_um=outline, face_offset_um=z["face_offset_um"])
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
