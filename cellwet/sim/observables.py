"""Observables of a phase field: centre of mass, length, effective height, contact lengths,
contact angle, flow profiles.

Definitions (paper; docs/model.md, "Observables"): ``x_c = int x phi / int phi``; the cell outline is phi = 1/2;
``H_eff = (1/L) int H(x) dx`` with ``H(x) = int phi dy`` over the space accessible to the cell
and L the length of the phi = 1/2 outline along x; a contact length is the length of the substrate
face (y = y_face) where phi > 1/2.

The accessible space is weighted by ``1 - chi`` with chi the substrate field averaged over each
grid cell (``SceneGeometry.chi_cells``), not masked by ``chi < 1/2``: a face sharper than a grid
row made the mask jump by a whole row as the face moved by a fraction of one, and H_eff with it
(4% at the standard spacing between faces 0.2 um apart; docs/performance.md). Passed a
point-sampled chi, the functions still work and agree where the substrate is resolved.
"""

from __future__ import annotations

import numpy as np

from cellwet.sim.geometry import wrap
from cellwet.sim.grid import Grid


def centre_of_mass_x(phi: np.ndarray, grid: Grid) -> float:
    """x_c = int x phi / int phi, periodic-safe (distances are taken from the box centre)."""
    col = grid.row_sums(phi)
    xc0 = 0.5 * grid.lx_um
    d = wrap(grid.x.astype(np.float64) - xc0, grid.lx_um)
    total = col.sum()
    if total <= 0:
        return xc0
    return float(xc0 + (d * col).sum() / total)


def _length_above_half(profile: np.ndarray, spacing: float) -> float:
    """Length of the run of ``profile > 1/2`` around its maximum, ends linearly interpolated."""
    n = profile.size
    i0 = int(np.argmax(profile))
    if profile[i0] <= 0.5:
        return 0.0
    # walk left and right on the periodic axis
    left = 0.0
    i = i0
    for _ in range(n):
        j = (i - 1) % n
        if profile[j] <= 0.5:
            left += spacing * (profile[i] - 0.5) / (profile[i] - profile[j])
            break
        left += spacing
        i = j
    right = 0.0
    i = i0
    for _ in range(n):
        j = (i + 1) % n
        if profile[j] <= 0.5:
            right += spacing * (profile[i] - 0.5) / (profile[i] - profile[j])
            break
        right += spacing
        i = j
    return min(left + right, n * spacing)


PIECE_MIN_FRACTION = 0.02  # the smallest region counted as a piece of the cell


def count_pieces(phi: np.ndarray, *, min_fraction: float = PIECE_MIN_FRACTION) -> int:
    """Connected regions of ``phi > 1/2`` (periodic in x and y): 1 for one cell.

    Regions holding less than ``min_fraction`` of the grid points above 1/2 are not counted (a
    droplet of a few points is not a second cell). The observables here assume one connected
    cell; a cell that has split (it happens in a symmetric chamber at the paper's spacing,
    docs/performance.md) gives a centre-of-mass speed and an H_eff that describe no cell.
    """
    from scipy import ndimage as ndi

    lab, n = ndi.label(np.asarray(phi) > 0.5)
    if n == 0:
        return 0
    parent = list(range(n + 1))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in ((lab[:, 0], lab[:, -1]), (lab[0, :], lab[-1, :])):  # periodic wrap
        for u, v in zip(a, b):
            if u and v:
                parent[find(u)] = find(v)
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    merged: dict[int, int] = {}
    for k in range(1, n + 1):
        root = find(k)
        merged[root] = merged.get(root, 0) + int(sizes[k])
    total = sum(merged.values())
    return sum(1 for v in merged.values() if v >= min_fraction * total)


def accessible_weight(chi: np.ndarray) -> np.ndarray:
    """The fraction of each grid cell open to the cell, ``clip(1 - chi, 0, 1)``."""
    return np.clip(1.0 - np.asarray(chi, dtype=np.float64), 0.0, 1.0)


def cell_length(phi: np.ndarray, grid: Grid, chi: np.ndarray) -> float:
    """L: the x-extent where ``max_y phi (1 - chi) > 1/2`` (the phi = 1/2 outline within the
    accessible space).

    The row that holds the face counts with its open fraction, so for a cell that wets the face
    at a small angle L is about the extent one row above the face (short of the contact length
    by up to ``2 dy / tan(theta)``); :func:`contact_length` measures the face itself.
    """
    prof = (phi * accessible_weight(chi)).max(axis=0)
    return _length_above_half(prof, grid.dx)


def height_profile(phi: np.ndarray, grid: Grid, chi: np.ndarray) -> np.ndarray:
    """H(x) = int phi (1 - chi) dy, the cell's thickness in the accessible space (um)."""
    return grid.row_sums(phi * accessible_weight(chi))


def effective_height(phi: np.ndarray, grid: Grid, chi: np.ndarray) -> float:
    """H_eff = (1/L) int H(x) dx."""
    length = cell_length(phi, grid, chi)
    if length <= 0:
        return 0.0
    return float(height_profile(phi, grid, chi).sum() * grid.dx / length)


def contact_length(phi: np.ndarray, grid: Grid, face_y_um: float) -> float:
    """Length along the face y = face_y_um where phi > 1/2 (phi interpolated linearly in y)."""
    fy = grid.y_index(face_y_um)
    j = int(np.floor(fy)) % grid.ny
    w = fy - np.floor(fy)
    row = (1 - w) * phi[j] + w * phi[(j + 1) % grid.ny]
    return _length_above_half(row.astype(np.float64), grid.dx)


def outline(phi: np.ndarray, grid: Grid) -> np.ndarray:
    """The phi = 1/2 contour of the cell, as (N, 2) points (x_um, y_um) of the longest contour."""
    from skimage import measure

    contours = measure.find_contours(phi.astype(np.float64), 0.5)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=len)
    return np.column_stack([c[:, 1] * grid.dx, np.interp(c[:, 0], np.arange(grid.ny), grid.y)])


def fit_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Least-squares (Kasa) circle through points: returns (xc, yc, R)."""
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    xc, yc = sol[0] / 2, sol[1] / 2
    r = float(np.sqrt(sol[2] + xc * xc + yc * yc))
    return float(xc), float(yc), r


def cell_contact_line_y(phi: np.ndarray, grid: Grid, face_y_um: float) -> float:
    """Height of the cell's own contact line on a face below it (a bottom substrate): where the
    cell's phi = 1/2 outline meets the substrate.

    The diffuse cell reaches into the substrate's field, so its phi = 1/2 base lies below the
    chi = 1/2 face line (about 0.5 um at eps = 2 um). Taken in the column through the centre of
    mass, as the phi = 1/2 crossing nearest below the cell's bulk, searched within
    ``[face - 3 um, face + 3 um]``, interpolated linearly between rows.
    """
    col = phi[:, int(round(centre_of_mass_x(phi, grid) / grid.dx)) % grid.nx].astype(np.float64)
    y = grid.y
    rows = np.flatnonzero((y >= face_y_um - 3.0) & (y <= face_y_um + 3.0))
    for j in rows[:-1]:
        if col[j] < 0.5 <= col[j + 1]:
            return float(y[j] + (0.5 - col[j]) / (col[j + 1] - col[j]) * (y[j + 1] - y[j]))
    return float("nan")


def contact_angle(phi: np.ndarray, grid: Grid, face_y_um: float, margin_um: float) -> dict:
    """Contact angle of a static cell: a circle fitted to the outline more than ``margin_um``
    above the face, intersected with a contact line.

    Two contact lines (docs/validation.md, "Young's law"): the cell's own, where its phi = 1/2
    outline meets the substrate (:func:`cell_contact_line_y`; ``contact_angle_deg``, the one
    compared with Young's law), and the substrate's chi = 1/2 face line
    (``contact_angle_at_face_deg``, earlier releases' definition). For a line at height y_l,
    ``cos(theta) = -(y_centre - y_l) / R``; base length ``2 sqrt(R^2 - (y_c - y_l)^2)``; height the
    top of the outline above y_l.
    """
    nan = float("nan")
    pts = outline(phi, grid)
    pts = pts[pts[:, 1] > face_y_um + margin_um]
    y_line = cell_contact_line_y(phi, grid, face_y_um)
    if len(pts) < 8 or not np.isfinite(y_line):
        return dict(contact_angle_deg=nan, contact_angle_at_face_deg=nan, base_length_um=nan,
                    height_um=nan, radius_um=nan, contact_line_y_um=y_line)
    xc, yc, r = fit_circle(pts)

    def angle(y_l: float) -> float:
        return float(np.degrees(np.arccos(np.clip(-(yc - y_l) / r, -1.0, 1.0))))

    half = np.sqrt(max(r * r - (yc - y_line) ** 2, 0.0))
    return dict(contact_angle_deg=angle(y_line), contact_angle_at_face_deg=angle(face_y_um),
                base_length_um=float(2 * half), height_um=float(pts[:, 1].max() - y_line),
                radius_um=r, contact_line_y_um=y_line)


def young_cap(area_um2: float, adhesion_pN: float, tension_pN: float) -> dict:
    """Sharp-interface prediction: a circular cap of area A0 with Young's angle
    ``cos(theta) = A/gamma - 1``; area ``R^2 (theta - sin theta cos theta)``, base
    ``2 R sin theta``, height ``R (1 - cos theta)``. Complete wetting (A >= 2 gamma) has no cap."""
    c = adhesion_pN / tension_pN - 1.0
    if c >= 1.0:
        return dict(contact_angle_deg=0.0, base_length_um=float("inf"), height_um=0.0,
                    radius_um=float("inf"))
    c = max(c, -1.0)
    th = float(np.arccos(c))
    r = float(np.sqrt(area_um2 / (th - np.sin(th) * np.cos(th))))
    return dict(contact_angle_deg=float(np.degrees(th)), base_length_um=2 * r * np.sin(th),
                height_um=r * (1 - np.cos(th)), radius_um=r)


def vertical_flow_profile(phi: np.ndarray, ux: np.ndarray, grid: Grid, chi: np.ndarray) -> np.ndarray:
    """(1/L) int |phi u_x| dx at each height y (Fig. S6), um/s. The caption's u_x is the lab
    frame's; pass ``ux - v`` for the profile in the cell's frame."""
    length = cell_length(phi, grid, chi)
    if length <= 0:
        return np.zeros(grid.ny)
    return np.abs(phi * ux).sum(axis=1, dtype=np.float64) * grid.dx / length
