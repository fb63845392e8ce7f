"""What a scene places on the grid: substrate fields chi, protrusion bands G(psi), polarity rho_a,
and the initial cell.

Substrates (paper, Supplemental "Phase field model"): a substrate with its face at ``y_B`` is
``chi(y) = 1/2 - 1/2 tanh(3 (y - y_B) / delta)``. On a periodic box a half-space is not periodic,
so each substrate here is a slab of finite thickness whose far face is inert (no adhesion, no
repulsion; the cell never reaches it). ``chi`` of a chamber is the sum of the bottom and top slabs,
which equals the paper's chamber formula inside the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellwet import CellwetError
from cellwet.sim.grid import Grid
from cellwet.sim.params import BAND_RULES, Numerics, PhysicalParams
from cellwet.sim.terms.adhesion import substrate_well
from cellwet.sim.terms.double_well import double_well, double_well_derivative  # noqa: F401 (G' re-exported: phasefield)
from cellwet.sim.terms.friction import substrate_friction_Pa_s_per_um


CELL_AVERAGE_SUBSAMPLES = 32


def row_profile(profile, grid: Grid, *, sampling: str) -> np.ndarray:
    """A profile ``f(y)`` on the grid, as point values or as cell averages.

    ``cell_average``: ``(1/dy) int_{y_j - dy/2}^{y_j + dy/2} f dy`` by the midpoint rule on
    ``CELL_AVERAGE_SUBSAMPLES`` points per row. A substrate face is sharper than the grid at the
    standard spacing (``tanh(3 d/delta)`` with delta = 1 um spans 0.33 um, dy = 0.39 um); cell
    averages move continuously with the face and keep the profile's integral. They are also what
    the observables use for the accessible space (``SceneGeometry.chi_cells``). For the model's
    own fields they are an option (``Numerics.substrate_sampling``), not the default: the steady
    speed still moves by several percent as the face moves between rows (docs/performance.md),
    because the contact line the face shapes is itself under-resolved.
    """
    y = grid.y
    if sampling == "point":
        col = profile(y)
    else:
        k = CELL_AVERAGE_SUBSAMPLES
        frac = ((np.arange(k) + 0.5) / k - 0.5)[None, :]
        ax = grid.y_axis
        if ax is None:
            col = profile(y[:, None] + grid.dy * frac).mean(axis=1)
        else:  # mapped rows: a row's cell is [Y(s - ds/2), Y(s + ds/2)], weighted by dy = Y' ds
            sub = ax.y_of_s((np.arange(grid.ny) * grid.dy)[:, None] + grid.dy * frac)
            wts = 1.0 / ax.density(sub)
            col = (profile(sub) * wts).sum(axis=1) / wts.sum(axis=1)
    return np.broadcast_to(col[:, None], grid.shape).copy()


def wrap(d: np.ndarray, period: float) -> np.ndarray:
    """Map a coordinate difference into [-period/2, period/2)."""
    return (d + 0.5 * period) % period - 0.5 * period


def periodic_slab(y: np.ndarray, lo: float, hi: float, width: float, period: float) -> np.ndarray:
    """Smooth indicator of the interval [lo, hi] on a periodic axis.

    ``1/2 [tanh(3 (y - lo) / w) - tanh(3 (y - hi) / w)]`` summed over the periodic images, so it
    is smooth across the wrap. Each face has the paper's ``tanh(3 d / delta)`` profile.
    """
    out = np.zeros_like(y, dtype=float)
    for shift in (-period, 0.0, period):
        out += 0.5 * (np.tanh(3.0 * (y + shift - lo) / width) - np.tanh(3.0 * (y + shift - hi) / width))
    return out


@dataclass(frozen=True)
class Substrate:
    """One substrate: the face position, which side the cell is on, adhesion and friction."""

    face_y_um: float
    side: int  # +1: cell above the face (bottom substrate), -1: cell below it (top)
    adhesion_pN: float
    friction_Pa_s_per_um: float
    thickness_um: float

    def chi(self, y: np.ndarray, width: float, period: float, shift: float = 0.0) -> np.ndarray:
        """The substrate field chi: 1 inside the substrate, 0 in the cell's space. With ``shift``,
        the paper's chi(y + side*shift): the face moves ``shift`` into the substrate.

        Only the face moves; the far side of the slab stays where it is. (Shifting the whole
        slab moved its far side through the periodic wrap towards the other substrate's face in a
        chamber: the repulsion then reached 1 um below the bottom face but 1.8 um above the top
        one, and a symmetric cell left the bottom substrate.)"""
        if self.side > 0:
            lo, hi = self.face_y_um - self.thickness_um, self.face_y_um - shift
        else:
            lo, hi = self.face_y_um + shift, self.face_y_um + self.thickness_um
        return periodic_slab(y, lo, hi, width, period)

    def face_profile(self, y: np.ndarray, width: float, period: float) -> np.ndarray:
        """chi of the adhesive face alone, ``1/2 - side/2 tanh(3 (y - y_face)/delta)``, wrapped
        around the face (only G(chi) of it is used, which vanishes away from the face)."""
        d = wrap(y - self.face_y_um, period)
        return 0.5 - 0.5 * self.side * np.tanh(3.0 * d / width)

    def band_profile(self, y: np.ndarray, eps: float, band_width: float, period: float) -> np.ndarray:
        """psi of the protrusion band: ``1/2 + 1/2 tanh(3 [y_B + eps + lambda/2 - y] / lambda)``
        (bottom), mirrored for the top; centred a distance eps + lambda/2 from the face."""
        centre = self.face_y_um + self.side * (eps + 0.5 * band_width)
        d = wrap(y - centre, period)
        return 0.5 - 0.5 * self.side * np.tanh(3.0 * d / band_width)


@dataclass
class SceneGeometry:
    """Fields of a scene on a grid: substrates, chi, adhesion potential W, band G(psi)."""

    grid: Grid
    substrates: tuple[Substrate, ...]
    chi: np.ndarray  # total substrate field (friction)
    chi_cells: np.ndarray  # chi averaged over each grid cell (the observables' accessible space)
    friction: np.ndarray  # xi_s chi summed over substrates, pN s / um^3
    adhesion_potential: np.ndarray  # W(y) summed over substrates, pN / um
    band: np.ndarray  # G(psi) summed over substrates (protrusion band), or (1 - chi)
    bottom_y_um: float
    top_y_um: float | None


def face_positions(params: PhysicalParams, numerics: Numerics) -> list[float]:
    """Heights of the adhesive faces (before any face offset or sweep).

    One substrate: ``y_B`` = the slab's thickness. A chamber: the faces stand symmetrically about
    the box's mid-plane, ``y_B = (L_y - h)/2`` and ``y_T = y_B + h``, so that the mirror
    ``y -> L_y - y`` maps grid rows onto grid rows (row j onto row ny - j) and the two slabs, which
    meet at y = 0 across the periodic wrap, onto each other: a chamber whose two faces are alike
    is mirror-symmetric on the grid, not only in the continuum (docs/model.md, "Chambers")."""
    if params.chamber_height_um is None:
        return [numerics.substrate_thickness_um]
    y_b = 0.5 * (numerics.domain_y_um - params.chamber_height_um)
    return [y_b, y_b + params.chamber_height_um]


def combine_bands(bands: list[np.ndarray], rule: str, *, nearest_first: np.ndarray | None = None
                  ) -> np.ndarray:
    """The protrusion band G(psi) of a scene from the band of each face (bottom first).

    The paper gives psi_B for the bottom face and says "a similar expression is used for the top
    substrate", without saying how the two combine where they overlap (with eps = lambda = 2 um
    both bands are centred 3 um from their face, so in a 6 um chamber both peak on the mid-plane).
    The readings (``PhysicalParams.band_rule``):

    - ``max``: ``max(G_B, G_T)``: the active region is the union of the two bands, with one band's
      strength where they overlap (a point of actin is active or not; it does not push twice);
    - ``sum``: ``G_B + G_T``: the two stresses add (the stress on the mid-plane of a 6 um chamber
      is doubled);
    - ``nearest``: each point takes the band of the nearer face (``nearest_first``: True where
      the bottom face is the nearer), so each band acts only in its own half of the chamber (with
      equal bands this equals ``max`` for h >= 2 (eps + lambda/2) = 6 um and differs below);
    - ``bottom``: the bottom face's band only (the face the cells are loaded on).

    With one substrate every rule gives its one band. Each rule's integral over y is documented in
    docs/model.md and tested: ``sum`` integrates to ``lambda`` (two bands of lambda/2), ``bottom`` to
    lambda/2, ``max`` and ``nearest`` to between lambda/2 and lambda (lambda once the bands no
    longer overlap).
    """
    if rule not in BAND_RULES:
        raise CellwetError(f"parameter band_rule: expected one of {BAND_RULES}, got {rule!r}")
    if len(bands) == 1 or rule == "bottom":
        return bands[0].copy()
    if rule == "sum":
        return bands[0] + bands[1]
    if rule == "max":
        return np.maximum(bands[0], bands[1])
    if nearest_first is None:
        raise CellwetError("band_rule = nearest needs the faces' nearest-face mask")
    return np.where(nearest_first, bands[0], bands[1])


def build_geometry(params: PhysicalParams, numerics: Numerics, grid: Grid, *,
                   face_offset_um: float = 0.0) -> SceneGeometry:
    """Place the substrates, the adhesion potential and the protrusion band of a scene.

    ``W(chi) = -2 A G(chi)/delta + (g/2) chi(y + eps)`` for the bottom substrate (the top: eps ->
    -eps), so ``int -2A G(chi)/delta dy = -A``: an adhesion energy ``-A`` per contact length (held
    exactly on the grid; the well is the adhesion term's, :mod:`cellwet.sim.terms.adhesion`, and
    each substrate's friction coefficient the friction law's, :mod:`cellwet.sim.terms.friction`).
    ``face_offset_um`` translates the whole arrangement upward (every profile ``f(y)`` becomes
    ``f(y - offset)``): the face sweep (``Numerics.face_sweep_period_s``).
    """
    eps = params.interface_width_um
    delta = params.substrate_width_um
    thick = numerics.substrate_thickness_um
    ly = grid.ly_um
    if thick < 3 * delta:
        raise CellwetError(f"numerics substrate_thickness_um: expected >= 3*substrate_width_um = "
                           f"{3 * delta:g} um, got {thick:g}")
    faces = face_positions(params, numerics)
    y_b = faces[0]
    y_t = None
    if params.chamber_height_um is not None:
        y_t = faces[1]
        need = params.chamber_height_um + 2 * thick
        if need > ly + 1e-9:
            raise CellwetError(
                f"numerics domain_y_um: a chamber of height {params.chamber_height_um:g} um with "
                f"substrates {thick:g} um thick needs domain_y_um >= {need:g}, got {ly:g}")
        thick = y_b  # both slabs reach the wrap at y = 0, where they meet (mirror images)
    subs = [Substrate(y_b, +1, params.adhesion_pN,
                      substrate_friction_Pa_s_per_um(params, params.adhesion_pN), thick)]
    if y_t is not None:
        subs.append(Substrate(y_t, -1, params.adhesion_top_pN,
                              substrate_friction_Pa_s_per_um(params, params.adhesion_top_pN),
                              ly - y_t))  # the top slab fills the box up to the wrap
    offset = face_offset_um + numerics.face_offset_um

    def on_grid(profile, sampling=numerics.substrate_sampling):
        return row_profile(lambda y: profile(y - offset), grid, sampling=sampling)

    chi = np.zeros(grid.shape)
    chi_cells = np.zeros(grid.shape)
    friction = np.zeros(grid.shape)
    w = np.zeros(grid.shape)
    bands = []
    lam = params.effective_band_width_um
    for s in subs:
        c = on_grid(lambda y, s=s: s.chi(y, delta, ly))
        chi += c
        chi_cells += on_grid(lambda y, s=s: s.chi(y, delta, ly), sampling="cell_average")
        friction += s.friction_Pa_s_per_um * c
        well = on_grid(lambda y, s=s: double_well(s.face_profile(y, delta, ly)))
        w += substrate_well(well, on_grid(lambda y, s=s: s.chi(y, delta, ly, shift=eps)),
                            adhesion_pN=s.adhesion_pN, repulsion_pN_per_um=params.repulsion_pN_per_um,
                            dy_um=grid.row_width)
        if params.protrusion_mode in ("band", "band_fraction"):
            bands.append(on_grid(lambda y, s=s: double_well(s.band_profile(y, eps, lam, ly))))
    if params.protrusion_mode == "whole_front":
        band = np.clip(1.0 - chi, 0.0, 1.0)
    elif bands:
        nearer = None
        if len(subs) == 2:  # True where the bottom face is the nearer one
            nearer = on_grid(lambda y: (np.abs(wrap(y - y_b, ly)) <= np.abs(wrap(y - y_t, ly))).astype(float),
                             sampling="point") > 0.5
        band = combine_bands(bands, params.band_rule, nearest_first=nearer)
    else:
        band = np.zeros(grid.shape)
    dt = grid.dtype
    return SceneGeometry(grid, tuple(subs), chi.astype(dt), chi_cells, friction.astype(dt),
                         w.astype(dt), band.astype(dt), y_b + offset,
                         None if y_t is None else y_t + offset)


def polarity_field(grid: Grid, x_c: float, direction: int, width: float) -> np.ndarray:
    """rho_a: 1 on the front half of the cell, 0 on the rear, a tanh step of ``width`` at x_c.

    The paper uses a sharp step; a step spread over the interface width keeps the spectral
    divergence of the active stress free of Gibbs ringing. Distances are wrapped around x_c, so
    "front" stays right across the periodic boundary.
    """
    d = wrap(grid.X - x_c, grid.lx_um)
    return 0.5 * (1.0 + np.tanh(3.0 * direction * d / width))


def bridge_profile(grid: Grid, *, x_c: float, base_y: float, top_y: float, half_length: float,
                   eps: float, top_fraction: float = 1.0) -> np.ndarray:
    """A cell bridging a chamber: a stadium whose straight sides lie on the two faces and whose
    ends are half-disks of diameter ``top_y - base_y``, smoothed like :func:`cap_profile`.

    ``top_fraction = 1``: mirror-symmetric about the mid-plane (contact length ``2 half_length``
    on each face). Below 1 the half-length falls linearly with height to ``top_fraction *
    half_length`` at the top face (a cell loaded on the bottom that has not spread as far on the
    top; the distance is then approximate, which the smoothing does not mind)."""
    mid, r = 0.5 * (base_y + top_y), 0.5 * (top_y - base_y)
    frac = np.clip((grid.Y - base_y) / (top_y - base_y), 0.0, 1.0)
    length = half_length * (1.0 - (1.0 - top_fraction) * frac)
    ax = np.abs(wrap(grid.X - x_c, grid.lx_um)) - length
    d = np.where(ax <= 0, np.abs(grid.Y - mid) - r, np.hypot(np.maximum(ax, 0), grid.Y - mid) - r)
    return 0.5 * (1.0 - np.tanh(3.0 * d / eps))


def cap_profile(grid: Grid, *, x_c: float, base_y: float, radius: float, angle_rad: float,
                eps: float, top_y: float | None = None) -> np.ndarray:
    """A circular cap of contact angle ``angle_rad`` on the line ``y = base_y``, smoothed with the
    equilibrium interface ``phi = 1/2 (1 - tanh(3 d / eps))`` of the signed distance d.

    With ``top_y`` the cap is also cut by a ceiling (a cell squeezed in a chamber).
    """
    yc = base_y - radius * np.cos(angle_rad)
    dx = wrap(grid.X - x_c, grid.lx_um)
    d_disk = np.hypot(dx, grid.Y - yc) - radius
    d = np.maximum(d_disk, base_y - grid.Y)
    if top_y is not None:
        d = np.maximum(d, grid.Y - top_y)
    return 0.5 * (1.0 - np.tanh(3.0 * d / eps))


# the top face's share of the bottom contact in a chamber's "bottom_loaded" start
BOTTOM_LOADED_TOP_FRACTION = 0.7


def initial_cell(params: PhysicalParams, geometry: SceneGeometry, *, chamber_start: str = "bottom_loaded"
                 ) -> np.ndarray:
    """A truncated disk near the wetting shape (one substrate) or a bridge (a chamber), scaled so
    that int phi = A0.

    In a chamber (``Numerics.chamber_start``): ``"symmetric"``, a mirror-symmetric bridge that
    favours neither face; ``"bottom_loaded"`` (default), a bridge whose straight top side is
    :data:`BOTTOM_LOADED_TOP_FRACTION` of its bottom one (contacts 13.3 / 16.8 um for the 6 um
    chamber at draft, with the rounded ends), as for cells loaded on the bottom
    substrate that "cannot fully attach to the top" (paper, Results). In a symmetric chamber the
    mirror-symmetric steady state is unstable (docs/investigations/2026-12-16-chamber-symmetry.md):
    a symmetric start sits on it for ~250 s until roundoff has grown, then turns lopsided; the
    bottom-loaded start goes to the bottom-heavy state directly.

    The angle is Young's ``cos(theta) = A/gamma - 1`` clipped to [40, 140] deg: a start close to
    the final shape avoids the large transient flows of a far start (docs/model.md, "Initial shape").
    """
    grid = geometry.grid
    cos_t = np.clip(params.adhesion_pN / params.tension_pN - 1.0, np.cos(np.radians(140)),
                    np.cos(np.radians(40)))
    theta = float(np.arccos(cos_t))
    eps = params.interface_width_um
    # the diffuse cell reaches into the adhesive layer: start with phi > 1/2 on each face
    base = geometry.bottom_y_um - 0.25 * eps
    top = None if geometry.top_y_um is None else geometry.top_y_um + 0.25 * eps
    a0 = params.area_um2

    def shape(r: float) -> np.ndarray:
        if top is not None:  # a chamber: a bridge (Numerics.chamber_start)
            frac = 1.0 if chamber_start == "symmetric" else BOTTOM_LOADED_TOP_FRACTION
            return bridge_profile(grid, x_c=grid.lx_um / 2, base_y=base, top_y=top, half_length=r, eps=eps,
                                  top_fraction=frac)
        return cap_profile(grid, x_c=grid.lx_um / 2, base_y=base, radius=r, angle_rad=theta, eps=eps)

    def area(r: float) -> float:
        return grid.integrate(shape(r))

    lo, hi = 0.5, 4.0 * max(grid.lx_um, grid.ly_um)
    if area(hi) < a0:
        raise CellwetError(f"parameter area_um2: a cell of {a0:g} um^2 does not fit the "
                           f"{grid.lx_um:g} x {grid.ly_um:g} um domain; enlarge domain_x_um or domain_y_um")
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if area(mid) < a0 else (lo, mid)
    r = 0.5 * (lo + hi)
    phi = shape(r)
    # the cell must not reach the domain edges (periodic images would touch)
    half = phi > 0.5
    cols = np.flatnonzero(half.any(axis=0))
    if cols.size and (cols.min() * grid.dx < 2 * eps or (grid.nx - 1 - cols.max()) * grid.dx < 2 * eps):
        raise CellwetError(f"numerics domain_x_um: the initial cell ({cols.size * grid.dx:.1f} um "
                           f"long) does not fit {grid.lx_um:g} um with a margin of 2*eps")
    rows = np.flatnonzero(half.any(axis=1))
    if top is None and rows.size and grid.ly_um - grid.y[rows.max()] < 2 * eps:
        raise CellwetError(f"numerics domain_y_um: the initial cell ({grid.y[rows.max()]:.1f} "
                           f"um tall with the substrate) does not fit {grid.ly_um:g} um with a "
                           "margin of 2*eps")
    return phi.astype(grid.dtype)
