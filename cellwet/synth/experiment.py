"""A synthetic experiment laid out like the paper's, with ground truth.

Chambers 70 um wide of length 120/220/360 um and height 5/7/10 um, bottom coating PDMS or PEG,
several days, tens of cells per chamber. Cells move up the gradient (+x) with a persistent
random walk in direction; their mean speed per condition comes from :func:`condition_speed`.

Mapping from condition to speed (stated, not fitted): the rectangle model (Eq. 6) gives
``v = lambda beta / (4 nu H)``, so ``v = v_ref * h_ref / H_eff`` with ``H_eff`` the chamber height
for a cell that fills the chamber (PDMS/PDMS, symmetric) and ``H_eff * (1 - peg_thinning)`` for
the asymmetric PDMS/PEG chamber (a cell that spreads on the top only is thinner on average, as in
the model's Fig. 3d). ``v_ref = 10 um/min at h_ref = 7 um`` is of the size the paper reports; the
bottom/top contact ratio is 1 for PDMS and ``peg_ratio`` for PEG.

DIC frames are rendered from an optical-thickness map of each cell: the image is the derivative of
the thickness along the 45 deg shear axis (shear relief) on an uneven background, with Poisson
shot noise and Gaussian read noise. Files are OME-TIFF with physical metadata; truth goes to a
separate folder that the analysis never reads.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.analysis.io import write_ome_tiff
from cellwet.outputs import OutDir, provenance, write_csv, write_json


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
    cell_diameter_um: float = 10.0
    v_ref_um_per_min: float = 10.0
    h_ref_um: float = 7.0
    peg_thinning: float = 0.2
    peg_ratio: float = 0.55
    cell_cv: float = 0.25  # cell-to-cell variability of speed
    day_cv: float = 0.08  # day-to-day offsets
    turning_rate_per_s: float = 0.001  # rotational diffusion of the direction (rad^2/s)
    confocal_pixel_um: float = 0.25
    confocal_cells: int = 6
    confocal_time_points: int = 3
    null_condition: bool = False  # give PEG the PDMS speed (a designed null effect)

    @staticmethod
    def small() -> "SynthConfig":
        """The bundled experiment: one chamber length, 3 heights x 2 coatings x 3 days, 20 cells
        per chamber, 41 frames (10 min)."""
        return SynthConfig(lengths_um=(220.0,), days=3, cells_per_chamber=20, n_frames=41,
                           confocal_cells=5)


def condition_speed(cfg: SynthConfig, height_um: float, coating: str) -> float:
    """Designed mean speed (um/s) of a condition: ``v_ref h_ref / H_eff`` (see module doc)."""
    h_eff = height_um * (1 - cfg.peg_thinning if (coating == "PEG" and not cfg.null_condition) else 1.0)
    return cfg.v_ref_um_per_min / 60.0 * cfg.h_ref_um / h_eff


def condition_ratio(cfg: SynthConfig, coating: str) -> float:
    return cfg.peg_ratio if coating == "PEG" else 1.0


def simulate_tracks(cfg: SynthConfig, *, speed_um_per_s: float, length_um: float,
                    rng: np.random.Generator, day_factor: float) -> pd.DataFrame:
    """True trajectories (um, chamber coordinates with x from the chamber start)."""
    n, T, dt = cfg.cells_per_chamber, cfg.n_frames, cfg.frame_interval_s
    w = cfg.chamber_width_um
    r = 0.5 * cfg.cell_diameter_um
    speeds = speed_um_per_s * day_factor * np.clip(1 + cfg.cell_cv * rng.standard_normal(n), 0.2, None)
    x = rng.uniform(0, length_um, n)
    y = rng.uniform(r, w - r, n)
    theta = rng.normal(0, 0.3, n)
    rows = []
    for t in range(T):
        for i in range(n):
            rows.append((i, t, x[i], y[i]))
        theta += np.sqrt(2 * cfg.turning_rate_per_s * dt) * rng.standard_normal(n) - 0.05 * theta
        x = x + speeds * np.cos(theta) * dt
        y = y + speeds * np.sin(theta) * dt
        # walls reflect
        y = np.where(y < r, 2 * r - y, y)
        y = np.where(y > w - r, 2 * (w - r) - y, y)
    df = pd.DataFrame(rows, columns=["cell", "frame", "x_um", "y_um"])
    return df.merge(pd.DataFrame({"cell": range(n), "speed_um_per_s": speeds}), on="cell")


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
    from scipy import ndimage as ndi

    ny, nx = shape
    yy, xx = np.mgrid[0:ny, 0:nx].astype(float) * pixel_size_um
    img = np.zeros(shape)
    for cx, cy, area, ang in cells:
        a = np.sqrt(area / np.pi * 1.3)
        b = area / (np.pi * a)
        ca, sa = np.cos(ang), np.sin(ang)
        u = ((xx - cx) * ca + (yy - cy) * sa) / a
        v = (-(xx - cx) * sa + (yy - cy) * ca) / b
        r = np.sqrt(u * u + v * v)
        img += np.where(r <= 1, 0.5, 0) + np.exp(-((r - 1) * min(a, b) / 0.4) ** 2)
    img = ndi.gaussian_filter(img, 0.3 / pixel_size_um)
    sig = 100 + 1500 * img
    out = rng.poisson(sig).astype(float) + rng.normal(0, 10, shape)
    return np.clip(out, 0, 65535).astype(np.uint16)


def write_experiment(out: str | Path, cfg: SynthConfig | None = None, *, seed: int = 0,
                     force: bool = False) -> dict:
    """Render the whole experiment: images + manifest.csv in ``out``, truth in ``out/truth``."""
    cfg = cfg or SynthConfig()
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise CellwetError(f"--seed: expected an integer >= 0, got {seed!r}")
    rng = np.random.default_rng(seed)
    with OutDir(out, force=force, command="synth") as outp:
        return _write_experiment(outp, cfg, rng=rng, seed=seed)


def _write_experiment(outp: Path, cfg: SynthConfig, *, rng, seed: int) -> dict:
    (outp / "images").mkdir(exist_ok=True)
    truth_dir = outp / "truth"
    truth_dir.mkdir(exist_ok=True)
    (truth_dir / "masks").mkdir(exist_ok=True)
    px = cfg.pixel_size_um
    manifest, truth_tracks, truth_cells, truth_cond, truth_contact = [], [], [], [], []
    day_factors = np.clip(1 + cfg.day_cv * rng.standard_normal(cfg.days), 0.5, None)
    for day in range(1, cfg.days + 1):
        for L in cfg.lengths_um:
            for h in cfg.heights_um:
                for coat in cfg.coatings:
                    v = condition_speed(cfg, h, coat)
                    tr = simulate_tracks(cfg, speed_um_per_s=v, length_um=L, rng=rng,
                                         day_factor=day_factors[day - 1])
                    nx = int(np.ceil((L + 2 * cfg.margin_um) / px))
                    ny = int(np.ceil(cfg.chamber_width_um / px))
                    origin = (-cfg.margin_um, 0.0)
                    yy, xx = np.mgrid[0:ny, 0:nx]
                    bg = (1 + 0.15 * np.sin(2 * np.pi * xx / nx + rng.uniform(0, 6))
                          + 0.1 * yy / ny)
                    angles = rng.uniform(-0.3, 0.3, cfg.cells_per_chamber)
                    elong = rng.uniform(1.1, 1.4, cfg.cells_per_chamber)
                    frames, masks = [], []
                    for t in range(cfg.n_frames):
                        c = tr[tr.frame == t]
                        opl, lab = thickness_map((ny, nx), c, pixel_size_um=px, origin_um=origin,
                                            diameter_um=cfg.cell_diameter_um, angles=angles,
                                            elong=elong)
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
                                                vx_um_per_s=vx[ok].mean() if ok.any() else np.nan))
                    truth_cond.append(dict(day=day, chamber_height_um=h, bottom_coating=coat,
                                           chamber_length_um=L, designed_speed_um_per_s=v,
                                           day_factor=day_factors[day - 1]))
            # confocal pairs (one per height x coating x day; chamber length does not matter)
        for h in cfg.heights_um:
            for coat in cfg.coatings:
                ratio = condition_ratio(cfg, coat)
                cpx = cfg.confocal_pixel_um
                size = (int(60 / cpx), int(60 / cpx))
                n = cfg.confocal_cells
                # well-separated positions on a jittered grid
                gx = np.linspace(10, 50, 3)
                pos = [(gx[i % 3] + rng.uniform(-2, 2), 15 + 30 * (i // 3) + rng.uniform(-2, 2))
                       for i in range(n)]
                top_area = rng.uniform(60, 110, n)
                bot_area = top_area * ratio * np.clip(1 + 0.08 * rng.standard_normal(n), 0.6, 1.4)
                ang = rng.uniform(0, np.pi, n)
                tops, bots = [], []
                for t in range(cfg.confocal_time_points):
                    drift = np.array([0.3 * t, 0.0])
                    tops.append(render_confocal(size, [(p[0] + drift[0], p[1], a, g) for p, a, g in
                                                       zip(pos, top_area, ang)], pixel_size_um=cpx, rng=rng))
                    bots.append(render_confocal(size, [(p[0] + drift[0], p[1], a, g) for p, a, g in
                                                       zip(pos, bot_area, ang)], pixel_size_um=cpx, rng=rng))
                sample = f"h{h:g}_{coat}"
                for kind, stack in (("confocal_top", tops), ("confocal_bottom", bots)):
                    name = f"day{day}_{sample}_{kind}.ome.tif"
                    write_ome_tiff(outp / "images" / name, np.stack(stack), axes="TYX",
                                   pixel_size_um=cpx, frame_interval_s=2.0)
                    manifest.append(dict(path=f"images/{name}", kind=kind, day=day,
                                         chamber_height_um=h, bottom_coating=coat,
                                         chamber_length_um=np.nan, pixel_size_um="",
                                         frame_interval_s="", chamber_x0_um=0.0, sample=sample))
                for i in range(n):
                    truth_contact.append(dict(day=day, sample=sample, chamber_height_um=h,
                                              bottom_coating=coat, x_um=pos[i][0], y_um=pos[i][1],
                                              area_top_um2=top_area[i], area_bottom_um2=bot_area[i],
                                              area_ratio_bottom_over_top=bot_area[i] / top_area[i]))
    # one z-stack per height: actin (LimE) brighter near both substrates (Fig. S10c)
    for h in cfg.heights_um:
        nz = int(h / 0.5) + 1
        z = np.linspace(0, h, nz)
        prof = 0.5 + np.exp(-z / 1.0) + np.exp(-(h - z) / 1.0)
        size = (80, 80)
        yy, xx = np.mgrid[0:size[0], 0:size[1]]
        disk = ((xx - 40) ** 2 + (yy - 40) ** 2 < 25 ** 2).astype(float)
        stack = np.stack([np.clip(rng.poisson(100 + 800 * p * disk), 0, 65535) for p in prof]).astype(np.uint16)
        name = f"zstack_h{h:g}.ome.tif"
        import tifffile  # noqa: F401 (write_ome_tiff uses it)

        write_ome_tiff(outp / "images" / name, stack, axes="ZYX", pixel_size_um=0.25, z_step_um=0.5)
        manifest.append(dict(path=f"images/{name}", kind="zstack", day=1, chamber_height_um=h,
                             bottom_coating="PDMS", chamber_length_um=np.nan, pixel_size_um="",
                             frame_interval_s="", chamber_x0_um=0.0, sample=""))
    write_csv(outp / "manifest.csv", pd.DataFrame(manifest))
    write_csv(truth_dir / "tracks.csv", pd.concat(truth_tracks, ignore_index=True))
    cells = pd.DataFrame(truth_cells)
    write_csv(truth_dir / "cells.csv", cells)
    cond = pd.DataFrame(truth_cond)
    means = cells.groupby(["chamber_height_um", "bottom_coating", "chamber_length_um"])["vx_um_per_s"] \
        .mean().rename("true_mean_vx_um_per_s").reset_index()
    write_csv(truth_dir / "conditions.csv", means)
    write_csv(truth_dir / "days.csv", cond)
    write_csv(truth_dir / "contact.csv", pd.DataFrame(truth_contact))
    write_json(truth_dir / "synth.json", provenance(command="synth", seed=seed, config=asdict(cfg)))
    files = sorted((outp / "images").iterdir())
    return dict(n_files=len(files), checksums={f.name: hashlib.sha256(f.read_bytes()).hexdigest()
                                               for f in files})
