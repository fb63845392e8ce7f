"""Physical parameters (paper Table S1) and numerical settings, kept apart and validated when built.

Both are frozen dataclasses: build a new one with :func:`dataclasses.replace` or
:func:`with_overrides`, never mutate. Units are in the field names.

Unit system of the 2D cross-section (docs/model.md, "Readings at a glance"): lengths in um, time in s,
tension and adhesion are energies per length (pN), 2D stresses pN/um, force densities pN/um^2,
friction pN s/um^3 (= Pa s/um), viscosity pN s/um. Table S1 lists ``eta_a`` = 10^3 pN um^2, which
does not match the stress formula ``sigma = -eta_a G(psi) phi rho eps |grad phi|^2 n n``
dimensionally (a 2D stress, pN/um, needs eta_a in pN). The default is the unit reading: the printed
10^3 pN um^2 divided by the only length of the term squared, eps^2 = lambda^2 = 4 um^2, gives
``protrusion_coefficient = 250`` pN; and a chamber's two bands add (``band_rule = "sum"``, whose band
integral is lambda at every height, as the paper's scaling argument needs). The reasons and every
other reading's claims: docs/model.md "Readings at a glance" and docs/paper-figures.md "Readings"
(the previous default, 1000 pN with ``max``, is the reading ``printed`` of
``cellwet/paper/readings.toml``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from cellwet import CellwetError
from cellwet.sim.terms.friction import FRICTION_LAWS

PROTRUSION_MODES = ("band", "band_fraction", "whole_front", "none")
# how the bottom and top faces' protrusion bands combine in a chamber (geometry.combine_bands)
BAND_RULES = ("max", "sum", "nearest", "bottom")
# readings of the oscillating protrusion's factor (terms.active.oscillation_amplitude)
OSCILLATION_FORMS = ("raised", "sin", "rectified")
STOKES_METHODS = ("richardson", "cg")


@dataclass(frozen=True)
class PhysicalParams:
    """Physical parameters of one scene (Table S1 defaults).

    Attributes map one-to-one to the paper's symbols: ``tension_pN`` = gamma,
    ``interface_width_um`` = eps, ``area_um2`` = A0, ``area_stiffness_pN_per_um`` = M_a,
    ``relaxation_um_per_s`` = Gamma, ``viscosity_pN_s_per_um`` = nu,
    ``damping_Pa_s_per_um`` = xi_d, ``friction_Pa_s_per_um`` = xi_s,
    ``protrusion_coefficient`` = eta_a, ``band_width_um`` = lambda,
    ``substrate_width_um`` = delta, ``repulsion_pN_per_um`` = g, ``adhesion_pN`` = A (bottom),
    ``adhesion_top_pN`` = A of the top substrate (None: no top substrate),
    ``chamber_height_um`` = h (None: a single substrate).
    """

    tension_pN: float = 20.0
    interface_width_um: float = 2.0
    area_um2: float = 120.0
    area_stiffness_pN_per_um: float = 20.0
    relaxation_um_per_s: float = 0.4
    viscosity_pN_s_per_um: float = 100.0
    damping_Pa_s_per_um: float = 0.05
    friction_Pa_s_per_um: float = 5.0
    protrusion_coefficient: float = 250.0
    band_width_um: float = 2.0
    substrate_width_um: float = 1.0
    repulsion_pN_per_um: float = 5000.0
    adhesion_pN: float = 20.0
    adhesion_top_pN: float | None = None
    chamber_height_um: float | None = None
    # polarity: +1 moves to +x, -1 to -x
    polarity: int = 1
    # friction tied to adhesion (Fig. 4): constant xi_s, linear xi_b + xi_l A/A_l,
    # exponential xi_b + xi_e exp(A/A_e) (terms.friction.substrate_friction_Pa_s_per_um)
    friction_law: str = "constant"
    friction_base_Pa_s_per_um: float = 1.0
    friction_linear_Pa_s_per_um: float = 5.0
    friction_linear_scale_pN: float = 1.0
    friction_exp_Pa_s_per_um: float = 1.0
    friction_exp_scale_pN: float = 7.0
    # protrusion: "band" (width lambda, Eq. 3), "band_fraction" (lambda = fraction*h, Fig. S7),
    # "whole_front" (factor (1-chi), Fig. S8), "none" (static scene)
    protrusion_mode: str = "band"
    band_fraction: float = 0.5
    # oscillating active stress (Fig. S12); None: constant. oscillation_form: the factor's
    # reading, "raised" (1 + sin(2 pi t/T))/2, "sin" the literal sin(2 pi t/T), "rectified"
    # max(0, sin(2 pi t/T)) (terms.active.oscillation_amplitude)
    oscillation_period_s: float | None = None
    oscillation_form: str = "raised"
    # a chamber's two protrusion bands: "sum" (default), "max", "nearest", "bottom" (geometry.combine_bands)
    band_rule: str = "sum"

    def __post_init__(self) -> None:
        positive = (
            "tension_pN", "interface_width_um", "area_um2", "relaxation_um_per_s",
            "viscosity_pN_s_per_um", "band_width_um", "substrate_width_um",
        )
        for name in positive:
            _require(name, getattr(self, name), lambda v: v > 0, "a positive number")
        non_negative = (
            "area_stiffness_pN_per_um", "damping_Pa_s_per_um", "friction_Pa_s_per_um",
            "protrusion_coefficient", "repulsion_pN_per_um", "adhesion_pN",
            "friction_base_Pa_s_per_um", "friction_linear_Pa_s_per_um",
            "friction_exp_Pa_s_per_um",
        )
        for name in non_negative:
            _require(name, getattr(self, name), lambda v: v >= 0, "a number >= 0")
        _require("friction_linear_scale_pN", self.friction_linear_scale_pN, lambda v: v > 0,
                 "a positive number")
        _require("friction_exp_scale_pN", self.friction_exp_scale_pN, lambda v: v > 0,
                 "a positive number")
        if self.adhesion_top_pN is not None:
            _require("adhesion_top_pN", self.adhesion_top_pN, lambda v: v >= 0, "a number >= 0")
        if (self.adhesion_top_pN is None) != (self.chamber_height_um is None):
            raise CellwetError(
                "parameters adhesion_top_pN and chamber_height_um: set both (a chamber) or neither "
                "(a single substrate)"
            )
        if self.chamber_height_um is not None:
            eps = self.interface_width_um
            _require("chamber_height_um", self.chamber_height_um, lambda v: v > 1.5 * eps,
                     f"a height above 1.5*interface_width_um = {1.5 * eps:g} um "
                     "(the cell needs a bulk between its two interfaces)")
        if self.polarity not in (1, -1):
            raise CellwetError(f"parameter polarity: expected +1 or -1, got {self.polarity!r}")
        if self.friction_law not in FRICTION_LAWS:
            raise CellwetError(f"parameter friction_law: expected one of {FRICTION_LAWS}, "
                               f"got {self.friction_law!r}")
        if self.protrusion_mode not in PROTRUSION_MODES:
            raise CellwetError(f"parameter protrusion_mode: expected one of {PROTRUSION_MODES}, "
                               f"got {self.protrusion_mode!r}")
        # checked whatever the mode, so that a value that would not be used is not taken silently
        _require("band_fraction", self.band_fraction, lambda v: 0 < v <= 1, "a number in (0, 1]")
        if self.protrusion_mode == "band_fraction":
            if self.chamber_height_um is None:
                raise CellwetError("parameter protrusion_mode='band_fraction' needs chamber_height_um")

        if self.band_rule not in BAND_RULES:
            raise CellwetError(f"parameter band_rule: expected one of {BAND_RULES}, got {self.band_rule!r}")
        if self.oscillation_form not in OSCILLATION_FORMS:
            raise CellwetError(f"parameter oscillation_form: expected one of {OSCILLATION_FORMS}, "
                               f"got {self.oscillation_form!r}")
        if self.oscillation_period_s is not None:
            _require("oscillation_period_s", self.oscillation_period_s, lambda v: v > 0,
                     "a positive number")

    @property
    def active(self) -> bool:
        """True when the scene has an active stress (a moving cell)."""
        return self.protrusion_mode != "none" and self.protrusion_coefficient > 0

    @property
    def effective_band_width_um(self) -> float:
        """lambda, or band_fraction * h for the Fig. S7 variant."""
        if self.protrusion_mode == "band_fraction":
            return self.band_fraction * float(self.chamber_height_um)
        return self.band_width_um

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SUBSTRATE_SAMPLING = ("point", "cell_average")
FRAMES = ("lab", "comoving", "constant")
PRECONDITIONERS = ("spectral", "rows")
CHAMBER_STARTS = ("bottom_loaded", "symmetric")


@dataclass(frozen=True)
class Numerics:
    """Numerical settings: grid, domain, time step, Stokes solver, stopping rules.

    ``nx, ny`` grid points; ``domain_x_um, domain_y_um`` periodic box; ``dt_s`` time step;
    ``stokes_method`` "richardson" (the paper's fixed-point iteration, made consistent) or "cg"
    (preconditioned conjugate gradients with the same spectral preconditioner);
    ``stokes_tol`` the relative stopping tolerance (for richardson the paper's
    max|u_{k+1}-u_k|/max|u_k|, for cg the relative residual); ``stokes_max_iter`` the cap;
    ``max_time_s`` the time limit; ``steady_tol``, ``steady_shape_tol``, ``steady_window_s`` and
    ``steady_speed_floor_um_per_s`` the steady-state rule (change of the speed between three
    consecutive half-windows under ``steady_tol |v| + steady_speed_floor_um_per_s``,
    and of the effective height, the cell length and the contact lengths over the window,
    :class:`cellwet.sim.run.SteadyState`; the shape's tolerance is tighter because
    the shape is smooth in time while the speed carries grid-crossing noise, and a shape still
    relaxing at 2e-3 per 20 s moved the steady speed of refined rows by 1.3% after a stop:
    docs/performance.md); ``steady_max_period_s`` the longest period of a limit cycle that counts
    as a steady state when its means over three whole periods agree to the same tolerances
    (:func:`cellwet.sim.run.limit_cycle`; 0: only a fixed state counts); ``sample_every_s`` the
    observable sampling interval; ``dtype`` "float64" or "float32"; ``substrate_sampling``
    how the substrate's y-profiles (chi, the adhesion well, the repulsion slab, the band) are put on
    the grid: "point" (the value at each row) or "cell_average" (the mean over each row's cell,
    so that a face moving by a fraction of a cell moves the discrete field continuously);
    ``face_refinement`` the row density at each substrate face relative to far from it (1: uniform
    rows; r > 1 maps the rows, :class:`cellwet.sim.grid.FaceRefinedAxis`),
    ``repulsion_refinement`` the same at the face of each repulsion slab (eps inside the
    substrate) and ``face_refinement_width_um`` the half-width of a refined band; ``frame`` the
    frame phi is advanced in: "lab", "comoving" (the grid moves with the cell's centre of mass,
    :meth:`cellwet.sim.model.CellModel.frame_velocity`) or "constant" (the grid moves at
    ``frame_velocity_um_per_s``, for checking that a result does not depend on the frame);
    ``stokes_preconditioner`` "spectral" (constant coefficients,
    :class:`cellwet.sim.stokes.SpectralPreconditioner`) or "rows" (on mapped rows, exact in y:
    :class:`cellwet.sim.stokes.MappedRowsPreconditioner`; the same as "spectral" on uniform rows);
    ``face_sweep_period_s`` (0: off) the period over which the substrates, with every field tied to
    them, are carried upward across one grid row relative to the grid, the cell with them
    (:meth:`cellwet.sim.model.CellModel.face_offset_um`): a steady window of whole periods then
    averages over where the faces fall between rows, which on uniform rows is the dominant error
    of one placement (docs/performance.md); uniform rows only, rounded to whole steps (>= 4).
    """

    nx: int = 128
    ny: int = 64
    domain_x_um: float = 50.0
    domain_y_um: float = 25.0
    dt_s: float = 0.01
    stokes_method: str = "richardson"
    stokes_tol: float = 1e-2
    stokes_max_iter: int = 50
    max_time_s: float = 300.0
    steady_tol: float = 2e-3
    steady_shape_tol: float = 5e-4
    steady_window_s: float = 20.0
    # the speed tolerance's absolute part (um/s): the rule's speed tolerance is steady_tol |v| +
    # this, so that a static cap (v ~ 1e-12 um/s) can be steady; 2e-4 until 2026-12-24 (eighth stop),
    # 0.4-1.1% of the default reading's speeds of Figs. 2-3, so that a run could stop 0.26% from its
    # steady speed under a 0.2% rule (docs/investigations/2026-12-24-steady-speed-floor.md)
    steady_speed_floor_um_per_s: float = 2e-5
    # the longest period (s) of a limit cycle the steady-state rule recognises (0: off;
    # :func:`cellwet.sim.run.limit_cycle`)
    steady_max_period_s: float = 60.0
    sample_every_s: float = 0.5
    dtype: str = "float64"
    phase_field_scheme: str = "semi_implicit"
    # spectral preconditioner L0 = xi0 - nu phitilde (lap + a grad div): phitilde, and a
    precond_phitilde: float = 1.0
    precond_grad_div: float = 1.0
    grad_floor: float = 1e-6
    # substrate thickness below y_B (single substrate) in um
    substrate_thickness_um: float = 3.0
    substrate_sampling: str = "point"
    face_refinement: float = 1.0
    repulsion_refinement: float = 1.0
    face_refinement_width_um: float = 0.6
    frame: str = "lab"
    frame_velocity_um_per_s: float = 0.0
    stokes_preconditioner: str = "spectral"
    face_sweep_period_s: float = 0.0
    # a fixed upward translation of the substrates (and the initial cell) relative to the grid
    # rows, for placement studies (cellwet bench --suite placement)
    face_offset_um: float = 0.0
    # a chamber's initial cell: "bottom_loaded" (straight top side 0.7 of the bottom one) or
    # "symmetric" (geometry.initial_cell)
    chamber_start: str = "bottom_loaded"

    def __post_init__(self) -> None:
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 8 or v % 2:
                raise CellwetError(f"numerics {name}: expected an even integer >= 8, got {v!r}")
        for name in ("domain_x_um", "domain_y_um", "dt_s", "stokes_tol", "max_time_s",
                     "steady_tol", "steady_shape_tol", "steady_window_s", "sample_every_s", "grad_floor",
                     "substrate_thickness_um"):
            _require(f"numerics {name}", getattr(self, name), lambda v: v > 0, "a positive number",
                     prefix="")
        if not isinstance(self.stokes_max_iter, int) or self.stokes_max_iter < 1:
            raise CellwetError(f"numerics stokes_max_iter: expected an integer >= 1, "
                               f"got {self.stokes_max_iter!r}")
        if self.stokes_method not in STOKES_METHODS:
            raise CellwetError(f"numerics stokes_method: expected one of {STOKES_METHODS}, "
                               f"got {self.stokes_method!r}")
        if self.phase_field_scheme not in ("explicit", "semi_implicit"):
            raise CellwetError("numerics phase_field_scheme: expected explicit or semi_implicit, "
                               f"got {self.phase_field_scheme!r}")
        _require("numerics precond_phitilde", self.precond_phitilde, lambda v: v > 0,
                 "a positive number", prefix="")
        _require("numerics precond_grad_div", self.precond_grad_div, lambda v: 0 <= v <= 1,
                 "a number in [0, 1]", prefix="")
        if self.substrate_sampling not in SUBSTRATE_SAMPLING:
            raise CellwetError(f"numerics substrate_sampling: expected one of {SUBSTRATE_SAMPLING}, "
                               f"got {self.substrate_sampling!r}")
        if self.stokes_preconditioner not in PRECONDITIONERS:
            raise CellwetError(f"numerics stokes_preconditioner: expected one of {PRECONDITIONERS}, "
                               f"got {self.stokes_preconditioner!r}")
        if self.stokes_preconditioner == "rows" and self.stokes_method != "richardson":
            raise CellwetError("numerics stokes_preconditioner = rows: expected stokes_method = "
                               "richardson (CG needs a preconditioner symmetric in the rows' weighted "
                               f"product), got {self.stokes_method!r}")
        if self.frame not in FRAMES:
            raise CellwetError(f"numerics frame: expected one of {FRAMES}, got {self.frame!r}")
        _require("numerics frame_velocity_um_per_s", self.frame_velocity_um_per_s, lambda v: True,
                 "a number (um/s)", prefix="")
        if self.frame_velocity_um_per_s != 0.0 and self.frame != "constant":
            raise CellwetError(f"numerics frame_velocity_um_per_s = {self.frame_velocity_um_per_s:g}: "
                               f"expected 0 unless frame = constant (frame is {self.frame!r})")
        _require("numerics face_offset_um", self.face_offset_um, lambda v: abs(v) <= self.dy_um + 1e-12,
                 f"a number (um) within one grid row ({self.domain_y_um / self.ny:.4g} um): it places "
                 "the faces between rows", prefix="")
        _require("numerics steady_speed_floor_um_per_s", self.steady_speed_floor_um_per_s, lambda v: v > 0,
                 "a positive number (um/s; without it a static cell is never steady)", prefix="")
        _require("numerics steady_max_period_s", self.steady_max_period_s, lambda v: v >= 0,
                 "a number >= 0 (s; 0: no periodic steady state)", prefix="")
        _require("numerics face_sweep_period_s", self.face_sweep_period_s, lambda v: v >= 0,
                 "a number >= 0 (s; 0: no sweep)", prefix="")
        if self.face_sweep_period_s > 0:
            if round(self.face_sweep_period_s / self.dt_s) < 4:
                raise CellwetError(f"numerics face_sweep_period_s = {self.face_sweep_period_s:g} s: "
                                   f"expected at least 4 steps of dt_s = {self.dt_s:g} s (or 0: no sweep)")
            if self.face_refinement != 1.0 or self.repulsion_refinement != 1.0:
                raise CellwetError(f"numerics face_sweep_period_s = {self.face_sweep_period_s:g} s with "
                                   "face_refinement / repulsion_refinement: mapped rows are tied to the "
                                   "faces and cannot sweep; set face_sweep_period_s=0")
        if self.face_offset_um != 0.0 and (self.face_refinement != 1.0 or self.repulsion_refinement != 1.0):
            raise CellwetError(f"numerics face_offset_um = {self.face_offset_um:g} um with face_refinement / "
                               "repulsion_refinement: mapped rows are tied to the faces; set face_offset_um=0")
        if self.chamber_start not in CHAMBER_STARTS:
            raise CellwetError(f"numerics chamber_start: expected one of {CHAMBER_STARTS}, "
                               f"got {self.chamber_start!r}")
        if self.dtype not in ("float64", "float32"):
            raise CellwetError(f"numerics dtype: expected float64 or float32, got {self.dtype!r}")
        for name in ("face_refinement", "repulsion_refinement"):
            _require(f"numerics {name}", getattr(self, name), lambda v: 1.0 <= v <= 20.0,
                     "a number in [1, 20] (1: no refinement)", prefix="")
        _require("numerics face_refinement_width_um", self.face_refinement_width_um,
                 lambda v: 0 < v <= 0.1 * self.domain_y_um, "a positive number <= domain_y_um / 10",
                 prefix="")

    @property
    def face_sweep_steps(self) -> int:
        """Steps per face sweep, ``face_sweep_period_s / dt_s`` rounded (0: no sweep)."""
        return int(round(self.face_sweep_period_s / self.dt_s)) if self.face_sweep_period_s > 0 else 0

    @property
    def face_sweep_period_steps_s(self) -> float:
        """The sweep's period as run: whole steps (0: no sweep)."""
        return self.face_sweep_steps * self.dt_s

    @property
    def dx_um(self) -> float:
        return self.domain_x_um / self.nx

    @property
    def dy_um(self) -> float:
        return self.domain_y_um / self.ny

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# Presets: each a measured choice (docs/performance.md).
PRESETS: dict[str, dict[str, Any]] = {
    # the paper's numerics: 256 x 256 on 50 x 50 um, dt 2e-3 s, fixed-point iteration with the
    # printed stopping rule (relative change < 0.1, at most 20 iterations)
    "paper": dict(nx=256, ny=256, domain_x_um=50.0, domain_y_um=50.0, dt_s=2e-3,
                  stokes_method="richardson", stokes_tol=0.1, stokes_max_iter=20,
                  phase_field_scheme="explicit", precond_phitilde=2.0, precond_grad_div=0.0),
    # a domain sized to the scene (25 um tall), eps/dx = 5, the warm-started fixed-point Stokes
    # iteration, phi advanced in the co-moving frame (its steady state does not depend on dt:
    # dt 1e-2 / 2e-2 / 5e-2 s give 0.1921 / 0.1924 / 0.1933 um/s), dt 2e-2, the faces swept
    # across a row every 10 s (two sweeps per steady window: the placement error of one
    # placement, +/-5%, averaged out) (docs/performance.md)
    "standard": dict(nx=128, ny=64, domain_x_um=50.0, domain_y_um=25.0, dt_s=2e-2,
                     stokes_method="richardson", stokes_tol=1e-2, stokes_max_iter=10,
                     frame="comoving", face_sweep_period_s=10.0),
    # the paper's spacing (eps/dx = 10) in the scene-sized box, co-moving, dt 2e-2, swept
    "accurate": dict(nx=256, ny=128, domain_x_um=50.0, domain_y_um=25.0, dt_s=2e-2,
                     stokes_method="richardson", stokes_tol=1e-2, stokes_max_iter=10,
                     frame="comoving", face_sweep_period_s=10.0),
    # quick looks: standard's rows with 80 columns (dx 0.625 um, eps/dx 3.2) at dt 4e-2, swept
    # like standard, a looser steady-state rule: steady speed +3.0% and H_eff +0.8% against the
    # refined-rows reference at 252x less wall time per simulated second than paper (128
    # columns: -0.4% at 190x, 96: +0.4% at 202x; the 64 x 32 grid of earlier releases was 38-83%
    # off and never steady; at dt 5e-2 the 6 um chamber's first step exceeds the advective CFL
    # limit, 0.58) (docs/performance.md)
    "draft": dict(nx=80, ny=64, domain_x_um=50.0, domain_y_um=25.0, dt_s=4e-2,
                  stokes_method="richardson", stokes_tol=1e-2, stokes_max_iter=10, steady_tol=5e-3,
                  steady_shape_tol=1.25e-3, frame="comoving", face_sweep_period_s=10.0),
}


def preset(name: str, **overrides: Any) -> Numerics:
    """Numerics of a named preset, overridden key by key (:func:`preset_overrides`)."""
    if name not in PRESETS:
        raise CellwetError(f"preset {name!r}: expected one of {sorted(PRESETS)}")
    return with_overrides(Numerics(**PRESETS[name]), preset_overrides(overrides))


def preset_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Overrides of a preset's numerics, with one rule: a preset's face sweep applies to uniform
    rows, so overrides that map the rows (``face_refinement`` or ``repulsion_refinement`` other
    than 1) without naming ``face_sweep_period_s`` turn the sweep off (mapped rows are tied to the
    faces); naming both is refused by :class:`Numerics`."""
    out = dict(overrides)
    mapped = any(out.get(k, 1.0) != 1.0 for k in ("face_refinement", "repulsion_refinement"))
    if mapped and "face_sweep_period_s" not in out:
        out["face_sweep_period_s"] = 0.0
    return out


def with_overrides(obj, overrides: Mapping[str, Any]):
    """A copy of a frozen dataclass with fields replaced; unknown keys are refused."""
    names = {f.name for f in fields(obj)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise CellwetError(f"unknown key {unknown[0]!r} for {type(obj).__name__}; known keys: "
                           + ", ".join(sorted(names)))
    return dataclasses.replace(obj, **dict(overrides))


def _require(name: str, value: Any, ok, expected: str, prefix: str = "parameter ") -> None:
    try:
        good = value is not None and not isinstance(value, bool) and math.isfinite(value) and ok(value)
    except TypeError:
        good = False
    if not good:
        raise CellwetError(f"{prefix}{name}: expected {expected}, got {value!r}")


# Peak memory of a run per grid point, in float64 arrays: measured 45-112 (tracemalloc, 3 steps of
# the built-in scenes at 256 x 128 and 256 x 256, standard and paper presets); 120 with a margin.
ARRAYS_PER_POINT = 120


def estimate_memory_bytes(numerics: Numerics) -> int:
    """About the peak memory a run on ``numerics``' grid takes (bytes)."""
    return int(ARRAYS_PER_POINT * numerics.nx * numerics.ny * 8)


def _available_memory_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    try:
        import os

        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(numerics: Numerics) -> None:
    """Refuse, before anything is allocated, a grid whose run would not fit in the memory
    available now (one line naming the grid)."""
    need = estimate_memory_bytes(numerics)
    avail = _available_memory_bytes()
    if avail is not None and need > avail:
        raise CellwetError(f"numerics grid {numerics.nx}x{numerics.ny}: a run needs about "
                           f"{need / 2 ** 30:.3g} GiB, {avail / 2 ** 30:.3g} GiB of memory are available; "
                           "use a smaller grid (--set grid=NX,NY) or a coarser preset")


MAX_STEPS = 1e8  # the paper's numerics take 1.5e5 steps to 300 s


def check_run_length(numerics: Numerics) -> None:
    """Refuse a time limit that cannot give a speed: a speed needs at least two samples after the
    start (``sample_every_s`` rounded to whole steps of ``dt_s``)."""
    steps = numerics.max_time_s / numerics.dt_s
    if steps > MAX_STEPS:
        raise CellwetError(f"numerics dt_s = {numerics.dt_s:g} s: {steps:.3g} steps to max_time_s = "
                           f"{numerics.max_time_s:g} s; expected at most {MAX_STEPS:.0e} (raise dt_s or "
                           "lower max_time_s)")
    every = max(1, int(round(numerics.sample_every_s / numerics.dt_s))) * numerics.dt_s
    if numerics.max_time_s < max(numerics.dt_s, 2 * every) - 1e-12:
        raise CellwetError(f"numerics max_time_s = {numerics.max_time_s:g} s: a speed needs at least "
                           f"two samples, {2 * every:g} s at sample_every_s = {numerics.sample_every_s:g} s "
                           f"(dt_s = {numerics.dt_s:g} s); raise max_time_s or lower sample_every_s")
