"""The synthetic experiment's model stage: one chamber simulation per (height, bottom coating),
reduced to the few quantised numbers and the cross-section that drive the renderer.

Coating to adhesion (:data:`COATING_ADHESION_PN`, as the demo's predictions state it): the top
face is PDMS, 30 pN; a PDMS bottom 30 pN too; a PEG bottom, to which cells barely adhere,
10 pN (the weak end of the paper's Fig. 3c,d sweep). Each condition is the ``chamber`` scene of
the preset with ``chamber_height_um``, ``adhesion_pN`` and ``adhesion_top_pN`` set, run through
the cached sweep runner (:func:`cellwet.sim.sweep.run_sweep`: the same cache as ``cellwet
reproduce`` and the demo's predictions), so

    cellwet simulate chamber --preset P --set chamber_height_um=H --set adhesion_pN=A --set adhesion_top_pN=T

reproduces a condition's speed.

Simulation floats may differ in their last bits between machines, so the values that drive the
renderer are quantised (:func:`quantise`): speeds to 4 significant digits, lengths to 0.01 um,
the thickness profile to 0.01 um on the fixed grid :data:`PROFILE_X_UM` (along the cell, from
its centre, front at +x) and the section lengths to 0.01 um on the fixed heights
:data:`PROFILE_Z_UM` (above the bottom face). The table of one model stage is
:data:`BUNDLED_TABLE` (committed; the bundle is rendered from it, so its bytes do not depend on
the machine that ran the simulations).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from cellwet import CellwetError
from cellwet.outputs import write_json

COATING_ADHESION_PN = {"PDMS": 30.0, "PEG": 10.0}
TOP_ADHESION_PN = 30.0
BUNDLED_TABLE = Path(__file__).resolve().parent / "model_conditions.json"
PROFILE_X_UM = tuple(round(-20.0 + 0.25 * i, 2) for i in range(161))  # -20 .. 20 um
PROFILE_Z_UM = tuple(round(0.5 * i, 2) for i in range(41))  # 0 .. 20 um above the bottom face


@dataclass(frozen=True)
class ModelCondition:
    """What the renderer takes from one simulation (quantised; see module doc).

    ``thickness_um[i]`` is the cell's thickness H(x) = the length of the column inside the
    phi = 1/2 outline, between the faces, at ``PROFILE_X_UM[i]`` from the section's centre of
    area (front at +x); ``section_length_um[k]`` the length along x of the horizontal section at
    ``PROFILE_Z_UM[k]`` above the bottom face (0 above the top face or the cell).
    ``contact_length_top_um`` is None for one substrate.
    """

    chamber_height_um: float | None
    bottom_coating: str
    adhesion_bottom_pN: float
    adhesion_top_pN: float | None
    preset: str
    speed_um_per_s: float
    contact_length_bottom_um: float
    contact_length_top_um: float | None
    effective_height_um: float
    cell_length_um: float
    steady: bool
    cache_key: str
    stop_reason: str = ""
    thickness_um: tuple = field(default=(), repr=False)
    section_length_um: tuple = field(default=(), repr=False)

    @property
    def contact_ratio_bottom_over_top(self) -> float:
        """L_bottom / L_top (NaN without a top contact)."""
        t = self.contact_length_top_um
        return self.contact_length_bottom_um / t if t else float("nan")


def quantise(x: float | None, *, digits: int | None = None, step: float | None = None) -> float | None:
    """``x`` rounded to ``digits`` significant digits or to a multiple of ``step`` (None stays)."""
    if x is None or not math.isfinite(x):
        return x
    if digits is not None:
        return 0.0 if x == 0 else float(f"{x:.{digits - 1}e}")
    return round(round(x / step) * step, 6)


def face_heights(params: dict, numerics: dict, face_offset_um: float = 0.0) -> tuple[float, float | None]:
    """(bottom, top) face heights (um) of a run from its ``params`` and ``numerics`` dicts
    (:func:`cellwet.sim.geometry.face_positions` plus the face offset)."""
    from cellwet.sim.geometry import face_positions

    ys = face_positions(SimpleNamespace(chamber_height_um=params.get("chamber_height_um")),
                        SimpleNamespace(domain_y_um=numerics["domain_y_um"],
                                        substrate_thickness_um=numerics["substrate_thickness_um"]))
    off = float(numerics.get("face_offset_um") or 0.0) + float(face_offset_um)
    return ys[0] + off, (ys[1] + off if len(ys) > 1 else None)


def cross_section(outline_um, *, bottom_y_um: float, top_y_um: float | None,
                  domain_x_um: float | None = None, step_um: float = 0.05) -> dict:
    """Thickness profile and horizontal section lengths of a 2D cell from its phi = 1/2 outline.

    The outline polygon is rasterised on a ``step_um`` grid and clipped to the accessible space
    ``bottom_y_um <= y <= top_y_um``; then ``H(x) = int inside dy`` and ``l(z) = int inside dx`` at
    height z above the bottom face. x is measured from the section's centre of area. An outline
    that wraps the periodic box (``domain_x_um``) is unwrapped first.
    """
    from matplotlib.path import Path as MplPath

    pts = np.asarray(outline_um, dtype=float)
    if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 2:
        raise CellwetError("cross-section: the run holds no cell outline (phi = 1/2 contour)")
    if domain_x_um and pts[:, 0].min() < 1.0 and pts[:, 0].max() > domain_x_um - 1.0:  # wraps x = 0
        pts = pts.copy()
        pts[:, 0] = np.where(pts[:, 0] < 0.5 * domain_x_um, pts[:, 0] + domain_x_um, pts[:, 0])
    top = top_y_um if top_y_um is not None else float(pts[:, 1].max()) + step_um
    xs = np.arange(pts[:, 0].min() - step_um, pts[:, 0].max() + 2 * step_um, step_um)
    ys = np.arange(bottom_y_um + 0.5 * step_um, top, step_um)
    xx, yy = np.meshgrid(xs, ys)
    inside = MplPath(pts).contains_points(np.column_stack([xx.ravel(), yy.ravel()])).reshape(xx.shape)
    h = inside.sum(axis=0) * step_um
    area = float(h.sum() * step_um)
    if area <= 0:
        raise CellwetError("cross-section: the cell outline holds no area between the faces")
    xc = float((xs * h).sum() * step_um / area)
    thick = np.interp(np.asarray(PROFILE_X_UM), xs - xc, h, left=0.0, right=0.0)
    sec = inside.sum(axis=1) * step_um
    z = ys - bottom_y_um
    zq = np.asarray(PROFILE_Z_UM)
    length = np.where(zq <= z.max() + 0.5 * step_um, np.interp(zq, z, sec), 0.0)
    return dict(thickness_um=tuple(quantise(float(v), step=0.01) for v in thick),
                section_length_um=tuple(quantise(float(v), step=0.01) for v in length),
                area_um2=area)


def condition_from_summary(summary: dict, *, bottom_coating: str, cache_key: str = "",
                           outline_um=None, face_offset_um: float = 0.0) -> ModelCondition:
    """A :class:`ModelCondition` from a run's summary (a cached sweep result or a
    ``cellwet simulate`` summary.json). The outline is the summary's ``outline_um`` unless given."""
    if summary.get("error"):
        raise CellwetError(f"model run {cache_key or ''}: failed ({summary['error']})")
    p, n = summary["params"], summary["numerics"]
    bottom, top = face_heights(p, n, face_offset_um)
    sec = cross_section(summary.get("outline_um") if outline_um is None else outline_um,
                        bottom_y_um=bottom, top_y_um=top, domain_x_um=n.get("domain_x_um"))
    c_top = summary.get("contact_length_top_um")
    return ModelCondition(
        chamber_height_um=p.get("chamber_height_um"), bottom_coating=bottom_coating,
        adhesion_bottom_pN=float(p["adhesion_pN"]),
        adhesion_top_pN=None if p.get("chamber_height_um") is None else float(p["adhesion_top_pN"]),
        preset=str(summary.get("preset", "")),
        speed_um_per_s=quantise(float(summary["speed_um_per_s"]), digits=4),
        contact_length_bottom_um=quantise(float(summary["contact_length_bottom_um"]), step=0.01),
        contact_length_top_um=None if c_top is None else quantise(float(c_top), step=0.01),
        effective_height_um=quantise(float(summary["effective_height_um"]), step=0.01),
        cell_length_um=quantise(float(summary["cell_length_um"]), step=0.01),
        steady=bool(summary.get("steady")), cache_key=cache_key,
        stop_reason=str(summary.get("stop_reason", "")),
        thickness_um=sec["thickness_um"], section_length_um=sec["section_length_um"])


def model_specs(heights_um, coatings, *, preset: str, max_time_s: float | None = None) -> list:
    """The sweep specs of the model stage, one per (height, coating), labelled with both."""
    from cellwet.sim.sweep import spec

    unknown = [c for c in coatings if c not in COATING_ADHESION_PN]
    if unknown:
        raise CellwetError(f"bottom_coating {unknown[0]!r}: the model has an adhesion for "
                           f"{sorted(COATING_ADHESION_PN)} only")
    return [spec("chamber", preset, {"chamber_height_um": float(h), "bottom_coating": c},
                 chamber_height_um=float(h), adhesion_pN=COATING_ADHESION_PN[c],
                 adhesion_top_pN=TOP_ADHESION_PN,
                 **({} if max_time_s is None else {"max_time_s": float(max_time_s)}))
            for h in heights_um for c in coatings]


def conditions_from_results(specs, results) -> list[ModelCondition]:
    """Model conditions from a sweep's specs and results (same order). A result without the
    values the renderer takes (the sweep cache checks its entries' schema, so only a result of
    another origin) is one line naming its cache key."""
    out = []
    for s, r in zip(specs, results):
        try:
            out.append(condition_from_summary(r, bottom_coating=r["bottom_coating"], cache_key=s.key()))
        except (KeyError, TypeError, ValueError) as exc:
            raise CellwetError(f"model run {s.key()}: its result has no usable {exc} "
                               f"({type(exc).__name__}; expected a finished chamber run's summary)") from None
    return out


def run_model_stage(heights_um, coatings, *, preset: str = "standard", cache_dir: str | Path,
                    jobs: int = 1, max_time_s: float | None = None, progress: bool = True
                    ) -> tuple[list[ModelCondition], list[dict]]:
    """Run (or read from ``cache_dir``) one chamber simulation per (height, coating)."""
    from cellwet.sim.sweep import run_sweep

    specs = model_specs(heights_um, coatings, preset=preset, max_time_s=max_time_s)
    results = run_sweep(specs, Path(cache_dir), jobs=jobs, progress=progress)
    bad = [r for r in results if r.get("error")]
    if bad:
        r = bad[0]
        raise CellwetError(f"model stage: the chamber run at h = {r['chamber_height_um']:g} um, "
                           f"{r['bottom_coating']} bottom failed ({r['error']})")
    return conditions_from_results(specs, results), results


def table_dict(conditions: list[ModelCondition], *, command: str = "") -> dict:
    """The JSON form of a model-condition table (what :func:`write_table` writes)."""
    return {"command": command, "profile_x_um": list(PROFILE_X_UM), "profile_z_um": list(PROFILE_Z_UM),
            "coating_adhesion_pN": COATING_ADHESION_PN, "top_adhesion_pN": TOP_ADHESION_PN,
            "conditions": [{**asdict(c), "thickness_um": list(c.thickness_um),
                            "section_length_um": list(c.section_length_um)} for c in conditions]}


def write_table(path: str | Path, conditions: list[ModelCondition], *, command: str = "") -> None:
    write_json(path, table_dict(conditions, command=command))


def read_table(path: str | Path = BUNDLED_TABLE) -> list[ModelCondition]:
    """The model conditions of a table written by :func:`write_table`."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        if list(d["profile_x_um"]) != list(PROFILE_X_UM) or list(d["profile_z_um"]) != list(PROFILE_Z_UM):
            raise ValueError("its profile grids are not this version's")
        return [ModelCondition(**{**c, "thickness_um": tuple(c["thickness_um"]),
                                  "section_length_um": tuple(c["section_length_um"])})
                for c in d["conditions"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CellwetError(f"model table {p}: expected a model-condition table written by cellwet "
                           f"synth ({type(exc).__name__}: {exc})") from None


def table_differences(a: list[ModelCondition], b: list[ModelCondition]) -> list[str]:
    """What differs between two tables (empty when they would render the same bytes); the cache
    keys and stop messages are not compared."""
    out = []
    ka = {(c.chamber_height_um, c.bottom_coating): c for c in a}
    kb = {(c.chamber_height_um, c.bottom_coating): c for c in b}
    for k in sorted(set(ka) | set(kb), key=str):
        if k not in ka or k not in kb:
            out.append(f"h = {k[0]} um {k[1]}: only in one table")
            continue
        da = {f: v for f, v in asdict(ka[k]).items() if f not in ("cache_key", "stop_reason")}
        db = {f: v for f, v in asdict(kb[k]).items() if f not in ("cache_key", "stop_reason")}
        diff = [f for f in da if da[f] != db[f]]
        if diff:
            out.append(f"h = {k[0]:g} um {k[1]}: " + ", ".join(
                f"{f} {da[f]} vs {db[f]}" if not isinstance(da[f], tuple) else f"{f}" for f in diff))
    return out


def condition_lookup(conditions: list[ModelCondition], height_um: float, coating: str) -> ModelCondition:
    for c in conditions:
        if c.chamber_height_um is not None and abs(c.chamber_height_um - height_um) < 1e-9 \
                and c.bottom_coating == coating:
            return c
    have = ", ".join(f"h = {c.chamber_height_um:g} um {c.bottom_coating}" for c in conditions)
    raise CellwetError(f"synthetic experiment: no model condition for h = {height_um:g} um, "
                       f"{coating} bottom (the model table has {have}); run the model stage for it")


def predictions_from_table(conditions: list[ModelCondition]):
    """A ``model_predictions.csv`` table (``cellwet compare``'s model side) from model conditions:
    the quantised values the experiment was rendered from."""
    import pandas as pd

    return pd.DataFrame([dict(chamber_height_um=c.chamber_height_um, bottom_coating=c.bottom_coating,
                              speed_um_per_s=c.speed_um_per_s, effective_height_um=c.effective_height_um,
                              contact_ratio_bottom_over_top=c.contact_ratio_bottom_over_top,
                              steady=c.steady, error="",
                              source=f"model table ({c.preset}), cache key {c.cache_key}")
                         for c in conditions])
