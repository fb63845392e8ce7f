"""A synthetic experiment laid out like the paper's, with ground truth, rendered from the model.

Chambers 70 um wide of length 120/220/360 um and height 5/7/10 um, bottom coating PDMS or PEG,
several days, tens of cells per chamber. Each (height, coating) is one chamber simulation
(:mod:`cellwet.synth.model_stage`: speed, contact lengths, H_eff and the cross-section, quantised);
the bundle renders from the committed table of those runs (``model_conditions.json``).

Cells are drawn around the model (docs/synthetic-experiment.md): a cell's speed up the gradient is
``v_model * d_day * c_cell`` with day factors ``d = 1 + day_cv z`` and cell factors
``c = 1 + cell_cv z`` (z standard normal, clipped at 0.5 and 0.2), each set divided by its mean
(over the days, over a chamber's cells) so that a condition's population mean is the model's
speed. The cell moves up the gradient (+x) at that speed; its heading theta is a persistent random
walk (as before) that carries it across the chamber (``dy = v sin(theta) dt``), so its V_x is its
speed. A cell's shape is the model's cross-section: the optical thickness is ``delta_n H(s)
sqrt(1 - (t / w(s))^2)`` along its heading s and across it t, with H(s) the simulated thickness
profile and an elliptical footprint of the section's length and width ``W`` (``cell_width_um``,
drawn per cell). Confocal footprints are ellipses of the simulated contact lengths by the same
width (so the bottom/top area ratio is the model's contact-length ratio); z-stacks show the
horizontal section of the simulated cell at each slice height.

DIC frames are the derivative of the optical thickness along the 45 deg shear axis (shear relief)
on an uneven background, with Poisson shot noise and Gaussian read noise. Files are OME-TIFF with
physical metadata; truth goes to a separate folder that the analysis never reads.
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis.io import write_ome_tiff
from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.synth.model_stage import (PROFILE_X_UM, PROFILE_Z_UM, ModelCondition, condition_lookup,
                                       read_table, write_table)


@dataclass(frozen=True)
class SynthConfig:
    heights_um: tuple[float, ...] = (5.0, 7.0, 10.0)
    coatings: tuple[str, ...] = ("PDMS", "PEG")
    lengths_um: tuple[float, ...] = (120.0, 220.0, 360.0)
    days: int = 4
    cells_per_chamber: int = 20
    chamber_width_um: float = 70.0
    margin_um: float = 20.0  # flow-channel strip imaged at each end
    pixel_size_um: float = 0.8
    frame_interval_s: float = 15.0
    n_frames: int = 121
    cell_width_um: float = 9.0  # footprint width across the cell's heading (the 2D model has none)
    width_cv: float = 0.1  # cell-to-cell variability of that width
    delta_n: float = 0.12  # optical path per um of thickness in the DIC renderer
    granules_per_cell: int = 0  # organelle texture inside each cell (DIC; off: see docs)
    granule_um: float = 3.0  # their thickness amplitude (um)
    cell_cv: float = 0.25  # cell-to-cell variability of speed
    day_cv: float = 0.08  # day-to-day offsets
    turning_rate_per_s: float = 0.001  # rotational diffusion of the direction (rad^2/s)
    contact_size_cv: float = 0.1  # cell-to-cell variability of both contact lengths together
    contact_ratio_cv: float = 0.08  # cell-to-cell scatter of the bottom contact about the model's ratio
    confocal_pixel_um: float = 0.25
    confocal_cells: int = 6
    confocal_time_points: int = 3
    # image a confocal pair also where the model cell has no contact on one face (that slice shows
    # no cell: a contact area of zero); False images only the conditions with both contacts
    image_missing_contacts: bool = True
    null_condition: bool = False  # every coating of a height gets the first coating's model speed

    def __post_init__(self):
        # heights and lengths as floats: they name the random streams (stream()), so 5 and 5.0 must
        # draw the same cells
        for name in ("heights_um", "lengths_um"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))

    @staticmethod
    def small() -> "SynthConfig":
        """The bundled experiment: one chamber length, 3 heights x 2 coatings x 3 days, 15 cells
        per 360 um chamber, 41 frames 7.5 s apart (5 min). Designed for the cells of the reading
        `printed` (7-21 um/min), so the movie is short and the chamber long enough that a cell stays in
        the window for most of it; the default reading's cells (1.4-4.7 um/min) stay in it throughout
        (docs/synthetic-experiment.md, "The small bundle's design")."""
        return SynthConfig(lengths_um=(360.0,), days=3, cells_per_chamber=15, n_frames=41,
                           frame_interval_s=7.5, confocal_cells=5)


def centred_factors(n: int, cv: float, floor: float, rng: np.random.Generator) -> np.ndarray:
    """``1 + cv z`` (z standard normal), clipped at ``floor``, divided by its mean (mean 1)."""
    f = np.clip(1 + cv * rng.standard_normal(n), floor, None)
    return f / f.mean()


def condition_model(conditions: list[ModelCondition], cfg: SynthConfig, height_um: float,
                    coating: str) -> tuple[ModelCondition, float]:
    """The model condition of (height, coating) and the speed its cells are drawn around (the
    first coating's model speed with ``null_condition``)."""
    m = condition_lookup(conditions, height_um, coating)
    v = condition_lookup(conditions, height_um, cfg.coatings[0]).speed_um_per_s if cfg.null_condition \
        else m.speed_um_per_s
    if not (np.isfinite(v) and v > 0):
        raise CellwetError(f"model condition h = {height_um:g} um {coating}: speed {v} um/s; the "
                           "synthetic cells need a positive model speed")
    return m, float(v)


def simulate_tracks(cfg: SynthConfig, *, speed_um_per_s: float, length_um: float,
                    rng: np.random.Generator, day_factor: float) -> pd.DataFrame:
    """True trajectories (um, chamber coordinates with x from the chamber start) and headings.

    Each cell's speed up the gradient is ``speed * day_factor * c`` (c: :func:`centred_factors`);
    it moves ``dx = v dt`` and ``dy = v sin(theta) dt`` with theta a persistent random walk
    (rotational diffusion ``turning_rate_per_s``, relaxing to +x at 5% per frame); the side walls
    reflect it.
    """
    n, T, dt = cfg.cells_per_chamber, cfg.n_frames, cfg.frame_interval_s
    w = cfg.chamber_width_um
    r = 0.5 * cfg.cell_width_um
    speeds = speed_um_per_s * day_factor * centred_factors(n, cfg.cell_cv, 0.2, rng)
    x = rng.uniform(0, length_um, n)
    y = rng.uniform(r, w - r, n)
    theta = rng.normal(0, 0.3, n)
    rows = []
    for t in range(T):
        for i in range(n):
            rows.append((i, t, x[i], y[i], theta[i]))
        theta = theta + np.sqrt(2 * cfg.turning_rate_per_s * dt) * rng.standard_normal(n) - 0.05 * theta
        x = x + speeds * dt
        y = y + speeds * np.sin(theta) * dt
        # walls reflect
        out_lo, out_hi = y < r, y > w - r
        y = np.where(out_lo, 2 * r - y, y)
        y = np.where(out_hi, 2 * (w - r) - y, y)
        theta = np.where(out_lo | out_hi, -theta, theta)
    df = pd.DataFrame(rows, columns=["cell", "frame", "x_um", "y_um", "heading_rad"])
    return df.merge(pd.DataFrame({"cell": range(n), "speed_um_per_s": speeds}), on="cell")


def section_shape(model: ModelCondition) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(s, H(s)) of the model's thickness profile where it is positive, the section's length and
    its mid-point (um, s from the centre of area, front at +s)."""
    xs, h = np.asarray(PROFILE_X_UM), np.asarray(model.thickness_um, dtype=float)
    on = np.flatnonzero(h > 0)
    if not len(on):
        raise CellwetError(f"model condition h = {model.chamber_height_um} um {model.bottom_coating}: "
                           "its thickness profile is empty")
    lo, hi = xs[on[0]] - 0.125, xs[on[-1]] + 0.125
    return xs, h, hi - lo, 0.5 * (lo + hi)


def model_thickness_map(shape: tuple[int, int], cells: pd.DataFrame, *, pixel_size_um: float,
                        origin_um: tuple[float, float], model: ModelCondition, widths_um: np.ndarray,
                        delta_n: float, granules: np.ndarray | None = None,
                        granule_radius_um: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Optical thickness of cells shaped by the model's cross-section, and the true labels.

    Along a cell's heading s (column ``heading_rad``) and across it t, the thickness is
    ``H(s) sqrt(1 - (t / w(s))^2)`` with H the model's thickness profile (um) and
    ``w(s) = (W/2) sqrt(1 - ((s - s_mid) / (L/2))^2)`` the half-width of an elliptical footprint
    of the section's length L and the cell's width W: the section through the cell's mid-line
    is the simulated one. The image is ``delta_n`` times the summed thickness (um of optical
    path); the labels are cell id + 1 where that cell is the thickest, 0 outside every cell.
    ``granules[cell]`` (k x 3: s, t, amplitude, um) adds Gaussian bumps of ``granule_radius_um``
    fixed in the cell's frame inside its footprint (organelles: the texture a flat cell shows).
    """
    xs, h, length, mid = section_shape(model)
    ny, nx = shape
    opl = np.zeros(shape)
    top = np.zeros(shape)
    labels = np.zeros(shape, dtype=np.uint8 if len(cells) < 255 else np.uint16)
    ids = cells["cell"].to_numpy() if "cell" in cells else np.arange(len(cells))
    reach = 0.5 * length + abs(mid) + 0.5 * float(np.max(widths_um, initial=0.0)) + 2 * pixel_size_um
    for cid, cx, cy, ang in zip(ids, cells["x_um"].to_numpy(), cells["y_um"].to_numpy(),
                                cells["heading_rad"].to_numpy()):
        i0 = max(0, int((cx - reach - origin_um[0]) / pixel_size_um))
        i1 = min(nx, int((cx + reach - origin_um[0]) / pixel_size_um) + 2)
        j0 = max(0, int((cy - reach - origin_um[1]) / pixel_size_um))
        j1 = min(ny, int((cy + reach - origin_um[1]) / pixel_size_um) + 2)
        if i1 <= i0 or j1 <= j0:
            continue
        yy, xx = np.mgrid[j0:j1, i0:i1].astype(float)
        dx = xx * pixel_size_um + origin_um[0] - cx
        dy = yy * pixel_size_um + origin_um[1] - cy
        ca, sa = np.cos(ang), np.sin(ang)
        sv = dx * ca + dy * sa
        tv = -dx * sa + dy * ca
        half = 0.5 * widths_um[int(cid) % len(widths_um)] * np.sqrt(
            np.clip(1 - ((sv - mid) / (0.5 * length)) ** 2, 0, None))
        hs = np.interp(sv, xs, h, left=0.0, right=0.0)
        inside = half > 0
        cell = np.where(inside, hs * np.sqrt(np.clip(1 - (tv / np.where(inside, half, 1.0)) ** 2, 0, None)), 0.0)
        if granules is not None and granules.shape[1]:
            bumps = np.zeros_like(cell)
            for gs, gt, ga in granules[int(cid) % len(granules)]:
                bumps += ga * np.exp(-((sv - gs) ** 2 + (tv - gt) ** 2) / (2 * granule_radius_um ** 2))
            cell = cell + np.where(cell > 0, bumps, 0.0)
        win = (slice(j0, j1), slice(i0, i1))
        opl[win] += delta_n * cell
        mine = cell > top[win]
        labels[win][mine] = cid + 1
        top[win] = np.maximum(top[win], cell)
    return opl, labels


def draw_granules(model: ModelCondition, cfg: SynthConfig, widths_um: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray:
    """``cfg.granules_per_cell`` granules per cell (s, t, amplitude; um) inside the inner 80% of
    its footprint, amplitudes ``granule_um * U(0.5, 1)``."""
    _, _, length, mid = section_shape(model)
    n, k = len(widths_um), cfg.granules_per_cell
    s = mid + 0.4 * length * rng.uniform(-1, 1, (n, k))
    reach = np.sqrt(np.clip(1 - ((s - mid) / (0.5 * length)) ** 2, 0, None))
    t = 0.4 * widths_um[:, None] * reach * rng.uniform(-1, 1, (n, k))
    return np.stack([s, t, cfg.granule_um * rng.uniform(0.5, 1.0, (n, k))], axis=-1)


def render_footprints(shape, cells: list[tuple[float, float, float, float, float]], *,
                      pixel_size_um: float, rng: np.random.Generator) -> np.ndarray:
    """Membrane-marker slice: each footprint (x, y, length, width, angle; um, rad) a filled
    ellipse of that length and width with a bright rim, blurred, on a dim background with
    noise; a footprint of zero length is absent."""
    return _membrane_slice(shape, [(cx, cy, 0.5 * length, 0.5 * width, ang)
                                   for cx, cy, length, width, ang in cells if length > 0],
                           pixel_size_um=pixel_size_um, rng=rng)


def _membrane_slice(shape, ellipses, *, pixel_size_um: float, rng: np.random.Generator) -> np.ndarray:
    """Each ellipse (x, y, semi-axis a, semi-axis b, angle; um, rad) filled at 0.5 with a
    Gaussian rim of 0.4 um, blurred by 0.3 um, as photon counts ``100 + 1500 I`` with shot and
    read noise (uint16)."""
    from scipy import ndimage as ndi

    ny, nx = shape
    yy, xx = np.mgrid[0:ny, 0:nx].astype(float) * pixel_size_um
    img = np.zeros(shape)
    for cx, cy, a, b, ang in ellipses:
        ca, sa = np.cos(ang), np.sin(ang)
        u = ((xx - cx) * ca + (yy - cy) * sa) / a
        v = (-(xx - cx) * sa + (yy - cy) * ca) / b
        r = np.sqrt(u * u + v * v)
        img += np.where(r <= 1, 0.5, 0) + np.exp(-((r - 1) * min(a, b) / 0.4) ** 2)
    img = ndi.gaussian_filter(img, 0.3 / pixel_size_um)
    sig = 100 + 1500 * img
    out = rng.poisson(sig).astype(float) + rng.normal(0, 10, shape)
    return np.clip(out, 0, 65535).astype(np.uint16)


def thickness_map(shape: tuple[int, int], cells: pd.DataFrame, *, pixel_size_um: float,
                  origin_um: tuple[float, float], diameter_um: float, angles: np.ndarray,
                  elong: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Optical thickness: an elliptical dome ``sqrt(1 - r^2)`` per cell (um of path), and the
    true label image (cell id + 1 where its dome is the thickest, 0 outside every cell; the id is
    the ``cell`` column, or the row number without one)."""
    ny, nx = shape
    yy, xx = np.mgrid[0:ny, 0:nx].astype(float)
    xx = xx * pixel_size_um + origin_um[0]
    yy = yy * pixel_size_um + origin_um[1]
    opl = np.zeros(shape)
    top = np.zeros(shape)
    labels = np.zeros(shape, dtype=np.uint8 if len(cells) < 255 else np.uint16)
    a0 = 0.5 * diameter_um
    ids = cells["cell"].to_numpy() if "cell" in cells else np.arange(len(cells))
    for cid, (cx, cy), ang, e in zip(ids, cells[["x_um", "y_um"]].to_numpy(), angles, elong):
        ca, sa = np.cos(ang), np.sin(ang)
        dx, dy = xx - cx, yy - cy
        u = (dx * ca + dy * sa) / (a0 * e)
        v = (-dx * sa + dy * ca) / (a0 / e)
        r2 = u * u + v * v
        dome = np.sqrt(np.clip(1 - r2, 0, None))
        opl += dome
        mine = dome > top
        labels[mine] = cid + 1
        top = np.maximum(top, dome)
    return opl, labels


def render_dic(opl: np.ndarray, *, rng: np.random.Generator, pixel_size_um: float,
               background: np.ndarray) -> np.ndarray:
    """Shear-relief DIC: ``I = I0 (1 + k d(OPL)/ds) * background`` + shot and read noise."""
    from scipy import ndimage as ndi

    sm = ndi.gaussian_filter(opl, 0.6 / pixel_size_um)
    gy, gx = np.gradient(sm, pixel_size_um)
    shear = (gx + gy) / np.sqrt(2)
    signal = 2000.0 * background * (1 + 1.2 * shear)
    img = rng.poisson(np.clip(signal, 0, None)).astype(float) + rng.normal(0, 15, signal.shape)
    return np.clip(img, 0, 65535).astype(np.uint16)


def render_confocal(shape, cells: list[tuple[float, float, float, float]], *, pixel_size_um: float,
                    rng: np.random.Generator) -> np.ndarray:
    """Membrane-marker slice: each footprint (x, y, area, angle) a filled ellipse with a bright
    rim, blurred, on a dim background with noise."""
    ellipses = []
    for cx, cy, area, ang in cells:
        a = np.sqrt(area / np.pi * 1.3)
        ellipses.append((cx, cy, a, area / (np.pi * a), ang))
    return _membrane_slice(shape, ellipses, pixel_size_um=pixel_size_um, rng=rng)


def write_experiment(out: str | Path, cfg: SynthConfig | None = None, *, seed: int = 0,
                     model: list[ModelCondition] | None = None, force: bool = False) -> dict:
    """Render the whole experiment: images + manifest.csv in ``out``, truth in ``out/truth``.

    ``model``: the model conditions (:mod:`cellwet.synth.model_stage`); default the committed
    table :data:`cellwet.synth.model_stage.BUNDLED_TABLE`."""
    cfg = cfg or SynthConfig()
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise CellwetError(f"--seed: expected an integer >= 0, got {seed!r}")
    model = read_table() if model is None else list(model)
    for h in cfg.heights_um:  # every condition has a model before anything is written
        for coat in cfg.coatings:
            condition_model(model, cfg, h, coat)
    with OutDir(out, force=force, command="synth") as outp:
        return _write_experiment(outp, cfg, seed=seed, model=model)


def stream(seed: int, *key) -> np.random.Generator:
    """The random stream of one part of the experiment (a movie, a confocal pair, a z-stack),
    derived from the seed and the part's name, so that each part's draws do not depend on how
    many the others made: a change in one condition's model values re-draws that condition only."""
    words = tuple(zlib.crc32(str(k).encode()) for k in key)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=words))


def model_columns(m: ModelCondition) -> dict:
    """The model's columns of ``truth/conditions.csv`` (docs/synthetic-experiment.md)."""
    return dict(adhesion_bottom_pN=m.adhesion_bottom_pN, adhesion_top_pN=m.adhesion_top_pN,
                preset=m.preset, model_speed_um_per_s=m.speed_um_per_s,
                model_contact_length_bottom_um=m.contact_length_bottom_um,
                model_contact_length_top_um=m.contact_length_top_um,
                model_contact_ratio_bottom_over_top=m.contact_ratio_bottom_over_top,
                model_effective_height_um=m.effective_height_um,
                model_cell_length_um=m.cell_length_um, model_steady=m.steady, cache_key=m.cache_key)


def confocal_layout(m: ModelCondition, cfg: SynthConfig, n: int, rng: np.random.Generator):
    """Footprint centres on a jittered 3-column grid spaced for the condition's largest contact,
    and the image size (px)."""
    longest = max(m.contact_length_bottom_um, m.contact_length_top_um or 0.0, 1.0)
    sx = 1.25 * longest * (1 + 3 * cfg.contact_size_cv) + 6.0
    sy = cfg.cell_width_um * (1 + 3 * cfg.width_cv) + 8.0
    rows = int(np.ceil(n / 3))
    pos = [(sx * (0.5 + i % 3) + rng.uniform(-1, 1), sy * (0.5 + i // 3) + rng.uniform(-1, 1))
           for i in range(n)]
    cpx = cfg.confocal_pixel_um
    return pos, (int(np.ceil(rows * sy / cpx)), int(np.ceil(3 * sx / cpx)))


def zstack_image(m: ModelCondition, cfg: SynthConfig, rng: np.random.Generator, *, pixel_size_um: float,
                 z_step_um: float) -> tuple[np.ndarray, np.ndarray]:
    """A cytoplasm-marker z-stack of one cell (slices from the bottom face up to the top face or the
    cell's top, ``z_step_um`` apart): slice z shows the horizontal section of the simulated cell
    at height z, an ellipse of the model's section length there by ``cell_width_um``. Returns the
    stack and the section lengths (um) at the slices."""
    zq, sec = np.asarray(PROFILE_Z_UM), np.asarray(m.section_length_um, dtype=float)
    top = m.chamber_height_um if m.chamber_height_um is not None else float(zq[sec > 0].max(initial=0.0))
    z = np.arange(0.0, top + 1e-9, z_step_um)
    lengths = np.interp(z, zq, sec)
    w = cfg.cell_width_um
    size = (int(np.ceil((w + 10) / pixel_size_um)), int(np.ceil((max(lengths.max(), w) + 10) / pixel_size_um)))
    ny, nx = size
    yy, xx = np.mgrid[0:ny, 0:nx].astype(float) * pixel_size_um
    cx, cy = 0.5 * nx * pixel_size_um, 0.5 * ny * pixel_size_um
    frames = []
    for ell in lengths:
        inside = (((xx - cx) / max(0.5 * ell, 1e-9)) ** 2 + ((yy - cy) / (0.5 * w)) ** 2 <= 1) if ell > 0 \
            else np.zeros(size, dtype=bool)
        frames.append(np.clip(rng.poisson(100 + 800 * inside.astype(float)), 0, 65535))
    return np.stack(frames).astype(np.uint16), lengths


def _write_experiment(outp: Path, cfg: SynthConfig, *, seed: int, model: list[ModelCondition]) -> dict:
    (outp / "images").mkdir(exist_ok=True)
    truth_dir = outp / "truth"
    truth_dir.mkdir(exist_ok=True)
    (truth_dir / "masks").mkdir(exist_ok=True)
    px = cfg.pixel_size_um
    manifest, truth_tracks, truth_cells, truth_cond, truth_contact, truth_z = [], [], [], [], [], []
    day_factors = centred_factors(cfg.days, cfg.day_cv, 0.5, stream(seed, "days"))
    for day in range(1, cfg.days + 1):
        for L in cfg.lengths_um:
            for h in cfg.heights_um:
                for coat in cfg.coatings:
                    m, v = condition_model(model, cfg, h, coat)
                    rng = stream(seed, "dic", day, L, h, coat)
                    tr = simulate_tracks(cfg, speed_um_per_s=v, length_um=L, rng=rng,
                                         day_factor=day_factors[day - 1])
                    nx = int(np.ceil((L + 2 * cfg.margin_um) / px))
                    ny = int(np.ceil(cfg.chamber_width_um / px))
                    origin = (-cfg.margin_um, 0.0)
                    yy, xx = np.mgrid[0:ny, 0:nx]
                    bg = (1 + 0.15 * np.sin(2 * np.pi * xx / nx + rng.uniform(0, 6))
                          + 0.1 * yy / ny)
                    widths = cfg.cell_width_um * centred_factors(cfg.cells_per_chamber, cfg.width_cv, 0.5, rng)
                    gran = draw_granules(m, cfg, widths, rng)
                    frames, masks = [], []
                    for t in range(cfg.n_frames):
                        c = tr[tr.frame == t]
                        opl, lab = model_thickness_map((ny, nx), c, pixel_size_um=px, origin_um=origin,
                                                       model=m, widths_um=widths, delta_n=cfg.delta_n,
                                                       granules=gran)
                        frames.append(render_dic(opl, rng=rng, pixel_size_um=px, background=bg))
                        masks.append(lab)
                    name = f"day{day}_L{L:g}_h{h:g}_{coat}_dic.ome.tif"
                    write_ome_tiff(truth_dir / "masks" / name.replace("_dic.", "_dic_labels."),
                                   np.stack(masks), axes="TYX", pixel_size_um=px,
                                   frame_interval_s=cfg.frame_interval_s)
                    write_ome_tiff(outp / "images" / name, np.stack(frames), axes="TYX",
                                   pixel_size_um=px, frame_interval_s=cfg.frame_interval_s)
                    manifest.append(dict(path=f"images/{name}", kind="dic", day=day,
                                         chamber_height_um=h, bottom_coating=coat,
                                         chamber_length_um=L, pixel_size_um="", frame_interval_s="",
                                         chamber_x0_um=cfg.margin_um, sample=""))
                    # truth in image coordinates (um from the image origin)
                    tt = tr.assign(file=name, x_image_um=tr.x_um + cfg.margin_um, day=day,
                                   chamber_height_um=h, bottom_coating=coat, chamber_length_um=L)
                    truth_tracks.append(tt)
                    lag = int(round(45.0 / cfg.frame_interval_s))
                    for cid, g in tt.groupby("cell"):
                        g = g.sort_values("frame")
                        inside = (g.x_um >= 30) & (g.x_um <= L - 30)
                        xs = g.x_um.to_numpy()
                        vx = (xs[lag:] - xs[:-lag]) / (lag * cfg.frame_interval_s)
                        ok = (inside.to_numpy()[lag:] & inside.to_numpy()[:-lag])
                        truth_cells.append(dict(file=name, cell=cid, day=day, chamber_height_um=h,
                                                bottom_coating=coat, chamber_length_um=L,
                                                speed_um_per_s=g.speed_um_per_s.iloc[0],
                                                width_um=widths[cid],
                                                vx_um_per_s=vx[ok].mean() if ok.any() else np.nan))
                    truth_cond.append(dict(day=day, chamber_height_um=h, bottom_coating=coat,
                                           chamber_length_um=L, model_speed_um_per_s=m.speed_um_per_s,
                                           drawn_around_um_per_s=v, day_factor=day_factors[day - 1]))
        # confocal pairs (one per height x coating x day; chamber length does not matter)
        for h in cfg.heights_um:
            for coat in cfg.coatings:
                m, _ = condition_model(model, cfg, h, coat)
                if not cfg.image_missing_contacts and not (m.contact_length_bottom_um > 0
                                                           and (m.contact_length_top_um or 0) > 0):
                    continue
                n = cfg.confocal_cells
                rng = stream(seed, "confocal", day, h, coat)
                pos, size = confocal_layout(m, cfg, n, rng)
                scale = np.clip(1 + cfg.contact_size_cv * rng.standard_normal(n), 0.5, 1.5)
                spread = np.clip(1 + cfg.contact_ratio_cv * rng.standard_normal(n), 0.6, 1.4)
                width = cfg.cell_width_um * np.clip(1 + cfg.width_cv * rng.standard_normal(n), 0.5, 1.5)
                top_len = (m.contact_length_top_um or 0.0) * scale
                bot_len = m.contact_length_bottom_um * scale * spread
                ang = rng.normal(0, 0.3, n)
                tops, bots = [], []
                for t in range(cfg.confocal_time_points):
                    drift = 0.3 * t
                    tops.append(render_footprints(size, [(p[0] + drift, p[1], ln, w, g) for p, ln, w, g in
                                                         zip(pos, top_len, width, ang)],
                                                  pixel_size_um=cfg.confocal_pixel_um, rng=rng))
                    bots.append(render_footprints(size, [(p[0] + drift, p[1], ln, w, g) for p, ln, w, g in
                                                         zip(pos, bot_len, width, ang)],
                                                  pixel_size_um=cfg.confocal_pixel_um, rng=rng))
                sample = f"h{h:g}_{coat}"
                for kind, stack in (("confocal_top", tops), ("confocal_bottom", bots)):
                    name = f"day{day}_{sample}_{kind}.ome.tif"
                    write_ome_tiff(outp / "images" / name, np.stack(stack), axes="TYX",
                                   pixel_size_um=cfg.confocal_pixel_um, frame_interval_s=2.0)
                    manifest.append(dict(path=f"images/{name}", kind=kind, day=day,
                                         chamber_height_um=h, bottom_coating=coat,
                                         chamber_length_um=np.nan, pixel_size_um="",
                                         frame_interval_s="", chamber_x0_um=0.0, sample=sample))
                for i in range(n):
                    a_top = np.pi / 4 * top_len[i] * width[i]
                    a_bot = np.pi / 4 * bot_len[i] * width[i]
                    truth_contact.append(dict(day=day, sample=sample, chamber_height_um=h,
                                              bottom_coating=coat, x_um=pos[i][0], y_um=pos[i][1],
                                              contact_length_top_um=top_len[i],
                                              contact_length_bottom_um=bot_len[i], width_um=width[i],
                                              area_top_um2=a_top, area_bottom_um2=a_bot,
                                              area_ratio_bottom_over_top=a_bot / a_top if a_top > 0 else np.nan))
    # one z-stack per height and coating: the simulated cell's horizontal sections
    for h in cfg.heights_um:
        for coat in cfg.coatings:
            m, _ = condition_model(model, cfg, h, coat)
            stack, lengths = zstack_image(m, cfg, stream(seed, "zstack", h, coat), pixel_size_um=0.25,
                                          z_step_um=0.5)
            name = f"zstack_h{h:g}_{coat}.ome.tif"
            write_ome_tiff(outp / "images" / name, stack, axes="ZYX", pixel_size_um=0.25, z_step_um=0.5)
            manifest.append(dict(path=f"images/{name}", kind="zstack", day=1, chamber_height_um=h,
                                 bottom_coating=coat, chamber_length_um=np.nan, pixel_size_um="",
                                 frame_interval_s="", chamber_x0_um=0.0, sample=""))
            truth_z.append(pd.DataFrame({"file": name, "chamber_height_um": h, "bottom_coating": coat,
                                         "z_index": np.arange(len(lengths)), "z_um": 0.5 * np.arange(len(lengths)),
                                         "model_section_length_um": lengths,
                                         "section_area_fraction": lengths / max(lengths.max(), 1e-12)}))
    write_csv(outp / "manifest.csv", pd.DataFrame(manifest))
    write_csv(truth_dir / "tracks.csv", pd.concat(truth_tracks, ignore_index=True))
    cells = pd.DataFrame(truth_cells)
    write_csv(truth_dir / "cells.csv", cells)
    means = cells.groupby(["chamber_height_um", "bottom_coating", "chamber_length_um"])["vx_um_per_s"] \
        .mean().rename("true_mean_vx_um_per_s").reset_index()
    means = pd.concat([means, pd.DataFrame([model_columns(condition_model(model, cfg, r.chamber_height_um,
                                                                          r.bottom_coating)[0])
                                            for r in means.itertuples()])], axis=1)
    write_csv(truth_dir / "conditions.csv", means)
    write_csv(truth_dir / "days.csv", pd.DataFrame(truth_cond))
    write_csv(truth_dir / "contact.csv", pd.DataFrame(truth_contact))
    write_csv(truth_dir / "zprofiles.csv", pd.concat(truth_z, ignore_index=True))
    write_table(truth_dir / "model_conditions.json", model, command="cellwet synth (the table this experiment "
                "was rendered from)")
    write_json(truth_dir / "synth.json", provenance(command="synth", seed=seed, config=asdict(cfg),
                                                    model=[model_columns(m) for m in model]))
    files = sorted((outp / "images").iterdir())
    return dict(n_files=len(files), checksums={f.name: hashlib.sha256(f.read_bytes()).hexdigest()
                                               for f in files})
