"""The rectangle theory checked against the simulator's own 2D Stokes solver.

phi is frozen as a smoothed rectangle (length L, height H, interface width eps) resting on the
bottom of its box, the active stress is the model's (Eq. 3) in a band of width lambda a distance
eps above the cell's bottom (or over the whole front height), and the simplified Stokes equation
of Eq. 4 is solved with viscosity ``nu phi``, uniform friction ``xi phi`` inside the cell and a
small damping outside:

``div[nu phi (grad u + grad u^T)] - (xi phi + xi_out) u + div(sigma^a) = 0``.

The speed of the shape is the least-squares rate at which the flow translates the outline,
``v_2D = int (u . grad phi) d_x phi / int (d_x phi)^2`` (from ``d_t phi = -u . grad phi = -v d_x phi``).
The theory gets the same vertically integrated stress ``sigma~_xx(x) = int sigma_xx dy`` and
gives ``v`` by Eq. 5 with the rectangle's height.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cellwet import CellwetError
from cellwet.outputs import OutDir, provenance, write_csv, write_json
from cellwet.report.theory_plots import plot_check
from cellwet.sim.front_stress import front_stress_prediction
from cellwet.sim.geometry import build_geometry, double_well, polarity_field
from cellwet.sim.grid import Grid
from cellwet.sim.params import Numerics, PhysicalParams
from cellwet.sim.stokes import SpectralPreconditioner, StokesOperator, solve_cg
from cellwet.sim.terms.active import active_stress
from cellwet.theory.rectangle import carlsson_speed
from cellwet.theory.two_rectangles import require_positive


@dataclass(frozen=True)
class RectangleCase:
    height_um: float
    length_um: float = 20.0
    band_width_um: float | None = 2.0  # None: stress over the whole front height
    interface_width_um: float = 1.0
    viscosity_pN_s_per_um: float = 100.0
    friction_Pa_s_per_um: float = 5.0
    protrusion_coefficient: float = 1000.0
    dx_um: float = 0.25
    outside_damping: float = 1e-3  # xi_out, as a fraction of xi

    def __post_init__(self) -> None:
        require_positive(**{k: v for k, v in vars(self).items()
                            if k not in ("band_width_um", "outside_damping") and v is not None})
        if self.band_width_um is not None:
            require_positive(band_width_um=self.band_width_um)
        if self.dx_um > 0.5 * self.interface_width_um:
            raise CellwetError(f"theory: dx_um (--dx-um) = {self.dx_um:g} um does not resolve the interface "
                               f"(width {self.interface_width_um:g} um); expected at most "
                               f"{0.5 * self.interface_width_um:g} um (two points across it)")
        points = ((self.length_um + 12 * self.interface_width_um + 8.0) / self.dx_um
                  * (self.height_um + 12 * self.interface_width_um) / self.dx_um)
        if points > 2 ** 24:
            raise CellwetError(f"theory: dx_um (--dx-um) = {self.dx_um:g} um gives a grid of "
                               f"{points:.3g} points for H = {self.height_um:g} um; expected at most "
                               f"{2 ** 24} (dx_um >= about 0.01 um)")


def rectangle_phi(grid: Grid, *, x_c: float, y0: float, length: float, height: float, eps: float):
    sx = 0.5 * (1 + np.tanh(3 * (0.5 * length - np.abs(grid.X - x_c)) / eps))
    sy = 0.5 * (1 + np.tanh(3 * (grid.Y - y0) / eps)) * 0.5 * (1 + np.tanh(3 * (y0 + height - grid.Y) / eps))
    return sx * sy


def solve_case(case: RectangleCase, *, tol: float = 1e-7, max_iter: int = 20000) -> dict:
    eps = case.interface_width_um
    lx = case.length_um + 12 * eps + 8.0
    ly = case.height_um + 12 * eps
    nx = 2 * int(np.ceil(lx / case.dx_um / 2))
    ny = 2 * int(np.ceil(ly / case.dx_um / 2))
    g = Grid(nx, ny, nx * case.dx_um, ny * case.dx_um)
    x_c = 0.5 * g.lx_um
    y0 = 6 * eps
    phi = rectangle_phi(g, x_c=x_c, y0=y0, length=case.length_um, height=case.height_um, eps=eps)
    if case.band_width_um is None:
        band = np.ones(g.shape)
    else:
        lam = case.band_width_um
        psi = 0.5 + 0.5 * np.tanh(3 * (y0 + eps + 0.5 * lam - g.Y) / lam)
        band = double_well(psi)
    phx, phy = g.gradient(phi)
    rho = polarity_field(g, x_c, 1, eps)
    sxx, sxy, syy = active_stress(phi, phx, phy, band, rho,
                                  protrusion_coefficient=case.protrusion_coefficient,
                                  interface_width_um=eps)
    fx = g.real(g.ikx * g.hat(sxx) + g.iky * g.hat(sxy))
    fy = g.real(g.ikx * g.hat(sxy) + g.iky * g.hat(syy))
    xi = case.friction_Pa_s_per_um
    drag = xi * phi + case.outside_damping * xi
    op = StokesOperator(g, case.viscosity_pN_s_per_um * np.clip(phi, 0, None) + 1e-3 * case.viscosity_pN_s_per_um, drag)
    pc = SpectralPreconditioner(g, xi0=xi, nu_phitilde=case.viscosity_pN_s_per_um, grad_div=1.0)
    z = np.zeros(g.shape)
    res = solve_cg(op, fx, fy, z, z, pc, tol=tol, max_iter=max_iter)
    v2d = float(((res.ux * phx + res.uy * phy) * phx).sum() / (phx * phx).sum())
    # the theory's input: sigma~_xx(x) = int sigma_xx dy, x relative to the cell centre
    stilde = sxx.sum(axis=0) * g.dy
    x = g.x - x_c
    v_theory = carlsson_speed(x, stilde, length_um=case.length_um, height_um=case.height_um,
                              viscosity_pN_s_per_um=case.viscosity_pN_s_per_um,
                              friction_Pa_s_per_um=xi)
    # the theory integrates over the rectangle [-L/2, L/2]: stress outside it (the diffuse tail) is
    # folded in by extending the integration range to the box, where sinh/sinh > 1 slightly
    return dict(height_um=case.height_um, band_width_um=case.band_width_um,
                length_um=case.length_um, v_2d_um_per_s=v2d, v_theory_um_per_s=v_theory,
                ratio_2d_over_theory=v2d / v_theory if v_theory else np.nan,
                integrated_stress_pN=float(np.trapezoid(stilde * (x > 0), x)),
                stokes_iterations=res.iterations, stokes_residual=res.residual,
                converged=res.converged)


def check_table(heights=(4.0, 6.0, 8.0, 10.0, 12.0), *, dx_um: float = 0.25, tol: float = 1e-7):
    """The three comparisons of the issue: lambda = 2 um fixed, lambda = H (whole front height),
    lambda / H = 0.5; one row per (case, H)."""
    rows = []
    for label, lam in (("band_2um", lambda h: 2.0), ("whole_front", lambda h: None),
                       ("band_half_height", lambda h: 0.5 * h)):
        for h in heights:
            r = solve_case(RectangleCase(height_um=h, band_width_um=lam(h), dx_um=dx_um), tol=tol)
            rows.append({"case": label, **r})
    return pd.DataFrame(rows)


def predict_from_run(run_dir) -> dict:
    """Predict a ``cellwet simulate`` run's speed from its final shape
    (:func:`cellwet.sim.front_stress.front_stress_prediction`)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise CellwetError(f"{run_dir}: not a folder (expected a cellwet simulate output folder)")
    try:
        s = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CellwetError(f"{run_dir / 'summary.json'}: not a cellwet simulate summary "
                           f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    need = ("params", "numerics", "effective_height_um", "speed_um_per_s")
    missing = [k for k in need if not isinstance(s, dict) or k not in s]
    if missing:
        raise CellwetError(f"{run_dir / 'summary.json'}: missing key(s) {', '.join(missing)} "
                           "(expected the summary of cellwet simulate)")
    if not isinstance(s["params"], dict) or not isinstance(s["numerics"], dict):
        raise CellwetError(f"{run_dir / 'summary.json'}: params and numerics must be objects")
    for k in ("effective_height_um", "speed_um_per_s"):
        v = s[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise CellwetError(f"{run_dir / 'summary.json'}: {k} = {v!r}; expected a finite number "
                               "(the run has no steady result to predict)")
    try:
        p = PhysicalParams(**s["params"])
        n = Numerics(**s["numerics"])
    except TypeError as exc:
        raise CellwetError(f"{run_dir / 'summary.json'}: params or numerics of another cellwet "
                           f"version ({exc})") from None
    try:
        f = np.load(run_dir / "fields.npz")
        phi = f["phi"]
        offset = float(f["face_offset_um"]) if "face_offset_um" in f.files else 0.0
    except Exception as exc:
        raise CellwetError(f"{run_dir / 'fields.npz'}: missing or unreadable "
                           f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    g = Grid(n.nx, n.ny, n.domain_x_um, n.domain_y_um)
    if phi.shape != g.shape:
        raise CellwetError(f"{run_dir / 'fields.npz'}: phi is {phi.shape}, the summary's grid {g.shape}")
    pred = front_stress_prediction(phi, g, p, build_geometry(p, n, g, face_offset_um=offset),
                                   s["effective_height_um"])
    v = pred["predicted_speed_um_per_s"]
    return dict(lambda_beta_pN=pred["lambda_beta_pN"], effective_height_um=s["effective_height_um"],
                predicted_speed_um_per_s=v, simulated_speed_um_per_s=s["speed_um_per_s"],
                ratio_simulated_over_predicted=s["speed_um_per_s"] / v if v else np.nan)


def write_check(out: str | Path, *, dx_um: float = 0.25, force: bool = False) -> pd.DataFrame:
    """``cellwet theory check``: :func:`check_table` at grid spacing ``dx_um``, written to ``out``
    (refused if not empty unless ``force``) as ``theory_check.csv``, ``theory_check.png`` and
    ``run.json``; returns the table."""
    with OutDir(out, force=force, command="theory check") as outp:
        df = check_table(dx_um=dx_um)
        write_csv(outp / "theory_check.csv", df)
        plot_check(df, outp / "theory_check.png")
        write_json(outp / "run.json", provenance(command="theory check", dx_um=dx_um))
    return df
