"""Continuation: start a sweep's run from the converged state of its nearest finished neighbour.

Two runs are neighbours when they are the same scene at the same preset with the same overrides,
except one numeric physical parameter (:data:`CONTINUABLE_KEYS`, e.g. ``adhesion_pN``,
``chamber_height_um``, ``friction_Pa_s_per_um``, ``protrusion_coefficient``). A sweep's runs are
put in an order that keeps neighbours close (:func:`continuation_plan`: lexicographic in the
numeric values, so that a one-parameter sweep is walked end to end and a map row by row), and
each run's parent is its nearest earlier neighbour by the distance of :func:`parameter_distance`.

The parent's final phi is carried onto the child's grid and box by :func:`map_phi`: where the
grids and faces agree, it is the same array; where they differ (a chamber of another height, a
box of another size), phi is interpolated periodically (cubic splines) with y mapped affinely
between the faces and x rescaled about the centre of mass so that the cell's area is kept,

    y_src = y_B,src + (y - y_B,dst) h_src / h_dst,    x_src = x_c,src + (x - L_x,dst / 2) h_dst / h_src,

(for one substrate, h_src / h_dst = 1: a shift of y to the new face). A continued run converges to
the same steady state as a cold one where the steady state is unique, so it keeps the cold run's
cache key; what it started from is recorded (``started_from``: the parent's key, or "cold").
These are pure functions of the scenes and arrays; :func:`cellwet.sim.sweep.run_sweep` schedules them.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from cellwet import CellwetError
from cellwet.sim.geometry import face_positions

# the physical keys along which a sweep may continue (numeric, continuous; a change of one of them
# moves the steady state continuously where it is unique)
CONTINUABLE_KEYS = (
    "adhesion_pN", "adhesion_top_pN", "chamber_height_um", "friction_Pa_s_per_um", "protrusion_coefficient",
    "damping_Pa_s_per_um", "tension_pN", "viscosity_pN_s_per_um", "band_width_um", "band_fraction",
    "area_um2", "friction_base_Pa_s_per_um", "friction_linear_Pa_s_per_um", "friction_exp_Pa_s_per_um",
)
COLD = "cold"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def neighbour_key(a: tuple[str, str, dict], b: tuple[str, str, dict]) -> str | None:
    """The one key of :data:`CONTINUABLE_KEYS` in which runs ``a`` and ``b`` differ, each given as
    ``(scene, preset, sets)``; None unless they are the same scene and preset and every other
    override is equal (a key set in one and not the other counts as a difference)."""
    (scene_a, preset_a, sets_a), (scene_b, preset_b, sets_b) = a, b
    if scene_a != scene_b or preset_a != preset_b:
        return None
    differ = [k for k in set(sets_a) | set(sets_b) if sets_a.get(k, None) != sets_b.get(k, None)]
    if len(differ) != 1:
        return None
    k = differ[0]
    if k not in CONTINUABLE_KEYS or not (_is_number(sets_a.get(k)) and _is_number(sets_b.get(k))):
        return None
    return k


def parameter_distance(a: float, b: float) -> float:
    """How far apart two values of a parameter are: ``|ln(b/a)|`` when both are positive (a sweep
    in log steps, Fig. 4a's friction, is as even as one in linear steps), else
    ``|b - a| / max(|a|, |b|)``."""
    if a > 0 and b > 0:
        return abs(math.log(b / a))
    scale = max(abs(a), abs(b))
    return 0.0 if scale == 0 else abs(b - a) / scale


def continuation_plan(runs: Sequence[tuple[str, str, dict]]) -> list[tuple[int, int | None]]:
    """The order of ``runs`` (each ``(scene, preset, sets)``) for a continued sweep, and each
    run's parent: ``[(index, parent_index or None), ...]``, parents before their children.

    The runs are sorted by scene, preset, their non-numeric overrides, then their numeric
    overrides in key order (a one-parameter sweep from its lowest value up; a map row by row), and
    each run's parent is its nearest neighbour (:func:`neighbour_key`,
    :func:`parameter_distance`) among the runs before it; ties go to the later one. A run without
    an earlier neighbour starts cold (a root)."""
    def sort_key(i: int):
        scene, preset, sets = runs[i]
        text = tuple(sorted((k, repr(v)) for k, v in sets.items() if not _is_number(v)))
        nums = tuple(sorted((k, float(v)) for k, v in sets.items() if _is_number(v)))
        return (scene, preset, text, nums)

    order = sorted(range(len(runs)), key=sort_key)
    plan: list[tuple[int, int | None]] = []
    for pos, i in enumerate(order):
        best, best_d = None, math.inf
        for j in order[:pos]:
            k = neighbour_key(runs[j], runs[i])
            if k is None:
                continue
            d = parameter_distance(float(runs[j][2][k]), float(runs[i][2][k]))
            if d <= best_d:
                best, best_d = j, d
        plan.append((i, best))
    return plan


def _axis_coordinates(numerics) -> tuple[np.ndarray, np.ndarray]:
    nx, ny = numerics.nx, numerics.ny
    return (np.arange(nx) * (numerics.domain_x_um / nx), np.arange(ny) * (numerics.domain_y_um / ny))


def _height_um(params, numerics) -> float:
    """The chamber's height (the distance between its faces), or 0 for one substrate."""
    faces = face_positions(params, numerics)
    return faces[1] - faces[0] if len(faces) == 2 else 0.0


def map_phi(phi: np.ndarray, *, src_params, src_numerics, dst_params, dst_numerics,
            src_face_offset_um: float = 0.0) -> np.ndarray:
    """The phase field ``phi`` of a run with ``src_params`` / ``src_numerics`` carried onto the grid
    and box of ``dst_params`` / ``dst_numerics`` (module docstring: y affine between the faces, x
    rescaled about the centre of mass by ``h_dst / h_src`` so that the area is kept, periodic
    cubic interpolation, clipped to [0, 1], 0 on rows that fall outside the source's box); the
    same array (copied) where grids and faces agree. ``src_face_offset_um``: how far a face sweep
    had carried the source's faces (its phi sits that much higher). Uniform rows only (mapped rows are refused)."""
    from scipy.ndimage import map_coordinates

    if src_numerics.face_refinement != 1.0 or src_numerics.repulsion_refinement != 1.0 or (
            dst_numerics.face_refinement != 1.0 or dst_numerics.repulsion_refinement != 1.0):
        raise CellwetError("continuation: mapping phi between rows refined at the faces is not supported; "
                           "run the sweep without continuation")
    if phi.shape != (src_numerics.ny, src_numerics.nx):
        raise CellwetError(f"continuation: the start state is {phi.shape}, its numerics' grid "
                           f"{(src_numerics.ny, src_numerics.nx)}")
    faces_s = face_positions(src_params, src_numerics)
    faces_d = face_positions(dst_params, dst_numerics)
    if len(faces_s) != len(faces_d):
        raise CellwetError("continuation: cannot map a one-substrate state into a chamber or back")
    same_grid = (src_numerics.nx, src_numerics.ny, src_numerics.domain_x_um, src_numerics.domain_y_um) == (
        dst_numerics.nx, dst_numerics.ny, dst_numerics.domain_x_um, dst_numerics.domain_y_um)
    if same_grid and np.allclose(faces_s, faces_d) and src_face_offset_um == 0.0:
        return np.array(phi, dtype=float, copy=True)
    xs, ys = _axis_coordinates(src_numerics)
    xd, yd = _axis_coordinates(dst_numerics)
    dx_s, dy_s = xs[1] - xs[0], ys[1] - ys[0]
    h_s, h_d = _height_um(src_params, src_numerics), _height_um(dst_params, dst_numerics)
    stretch = h_s / h_d if h_s > 0 else 1.0  # y_src per y_dst
    yb_s = faces_s[0] + src_face_offset_um
    y_src = yb_s + (yd - faces_d[0]) * stretch
    # the centre of mass, on the periodic source grid (mean angle of x)
    ang = 2 * np.pi * xs / src_numerics.domain_x_um
    w = phi.sum(axis=0)
    xc = (np.angle((w * np.exp(1j * ang)).sum()) % (2 * np.pi)) * src_numerics.domain_x_um / (2 * np.pi)
    x_src = xc + (xd - 0.5 * dst_numerics.domain_x_um) / stretch
    rows, cols = np.meshgrid(y_src / dy_s, x_src / dx_s, indexing="ij")
    out = map_coordinates(np.asarray(phi, dtype=float), [rows, cols], order=3, mode="grid-wrap")
    # rows that fall outside the source's box hold no cell (x is periodic, y is not the cell's)
    out[(y_src < 0) | (y_src >= src_numerics.domain_y_um), :] = 0.0
    return np.clip(out, 0.0, 1.0)


def start_state(phi: np.ndarray, *, src_scene, dst_scene, sweep_step: int = 0,
                ux: np.ndarray | None = None, uy: np.ndarray | None = None):
    """The :class:`cellwet.sim.model.State` a continued run of ``dst_scene`` starts from, given a
    finished run of ``src_scene`` (its final ``phi``, velocity and face-sweep step), its clock at 0.
    On the same grid and faces, with the same face sweep, the fields are kept as they are (the
    velocity warm-starts the first Stokes solve) and so is the sweep step; otherwise phi is mapped
    (:func:`map_phi`, with the source's sweep offset), the velocity starts at 0 and the sweep at its
    first step."""
    from cellwet.sim.model import State

    sn, dn = src_scene.numerics, dst_scene.numerics
    steps = sn.face_sweep_steps
    if sweep_step and not 0 <= sweep_step < max(steps, 1):
        raise CellwetError(f"continuation: sweep_step = {sweep_step}, expected 0 <= step < {max(steps, 1)}")
    grid = lambda n: (n.nx, n.ny, n.domain_x_um, n.domain_y_um)  # noqa: E731
    if (grid(sn) == grid(dn) and steps == dn.face_sweep_steps
            and np.allclose(face_positions(src_scene.params, sn), face_positions(dst_scene.params, dn))):
        zeros = np.zeros_like(phi, dtype=float)
        return State(np.array(phi, dtype=float), zeros if ux is None else np.array(ux, dtype=float),
                     zeros.copy() if uy is None else np.array(uy, dtype=float), sweep_step=sweep_step)
    offset = sweep_step * (sn.domain_y_um / sn.ny) / steps if steps else 0.0
    mapped = map_phi(phi, src_params=src_scene.params, src_numerics=sn, dst_params=dst_scene.params,
                     dst_numerics=dn, src_face_offset_um=offset)
    zeros = np.zeros_like(mapped)
    return State(mapped, zeros, zeros.copy())
