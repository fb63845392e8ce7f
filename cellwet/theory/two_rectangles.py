"""The two-rectangle cell (Supplemental Eqs. S9-S15): a rear rectangle [-L, 0] x [0, H2] and a front
rectangle (0, L] x [0, H1], H1 < H2, active stress in the front one.

With ``u2 = int_0^H2 u_x dy`` (rear) and ``u1 = int_0^H1 u_x dy`` (front), flow conservation (S10)
and force balance (S11) tie the two 1D problems together through a net flow C and net force F:

``H1 v_c = u1(L) = v_a - C/2 - alpha F/(2 kappa)``,  ``H2 v_c = u2(-L) = -C/2 + alpha F/(2 kappa)`` (S12)

``u1'(0) = pi_a + F/2 - alpha kappa C/2``,  ``u2'(0) = F/2 + alpha kappa C/2`` (S13)

with ``kappa = sqrt(xi/(2 nu))``, ``alpha = coth(kappa L/2)``, and (v_a, pi_a) the boundary speed
and stress of the front rectangle's problem with homogeneous (periodic-difference) conditions. The
closure assumed by the paper is ``u1'(0) / u2'(0) = beta``. Eliminating C = v_a - (H1+H2) v_c
and F = kappa (v_a - (H1-H2) v_c)/alpha from S12 and putting them in the closure gives

``v_c = [kappa v_a alpha^2 (1+beta) - kappa v_a (1-beta) - 2 alpha pi_a]
        / (kappa [alpha^2 (1+beta)(H1+H2) + (beta-1)(H1-H2)])``.

The printed Eq. S14 has ``+ kappa v_a (1-beta)`` in the numerator: a sign slip. The two agree at
beta = 1 and to leading order in alpha (S15); the finite-difference solve of the composite problem
agrees with the corrected form (tests/theory/test_rectangle_theory.py), not with the printed one.

and for alpha >> 1 (S15) ``v_c ~ v_a/(H1+H2) - 2 pi_a / (kappa alpha (1+beta)(H1+H2))``.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from cellwet import CellwetError
from cellwet.theory.rectangle import decay_rate


def require_positive(**values: float) -> None:
    """Refuse a geometry the two-rectangle model has no meaning for (one line naming the value)."""
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise CellwetError(f"theory: {name} (--{name.replace('_', '-')}) must be a finite "
                               f"number > 0, got {v!r}")


def front_boundary_terms(x_um, stress_pN, *, length_um: float, viscosity_pN_s_per_um: float,
                         friction_Pa_s_per_um: float) -> tuple[float, float]:
    """(v_a, pi_a) of ``2 nu u'' - xi u + sigma' = 0`` on [0, L] with u(L) = u(0), u'(L) = u'(0).

    With s = x - L/2 and a = L/2 (multiplying by cosh and sinh of kappa s and integrating):
    ``v_a = -int sigma sinh(kappa s) ds / (4 nu sinh(kappa a))``,
    ``pi_a = kappa int sigma cosh(kappa s) ds / (4 nu sinh(kappa a))``.
    """
    # the boundary terms and alpha = coth(kappa L/2) need friction (kappa > 0) and a length
    require_positive(length_um=length_um, friction_Pa_s_per_um=friction_Pa_s_per_um)
    nu = viscosity_pN_s_per_um
    k = decay_rate(viscosity_pN_s_per_um=nu, friction_Pa_s_per_um=friction_Pa_s_per_um)
    a = 0.5 * length_um
    s = np.asarray(x_um, float) - a
    sig = np.asarray(stress_pN, float)
    sh = np.sinh(k * a)
    v_a = -np.trapezoid(sig * np.sinh(k * s), s) / (4 * nu * sh)
    pi_a = k * np.trapezoid(sig * np.cosh(k * s), s) / (4 * nu * sh)
    return float(v_a), float(pi_a)


def speed_closed_form(v_a: float, pi_a: float, *, h1_um: float, h2_um: float, beta: float,
                      kappa: float, alpha: float, as_printed: bool = False) -> float:
    """Eq. S14, corrected (``as_printed=True``: the paper's sign of the kappa v_a (1-beta) term)."""
    require_positive(h1_um=h1_um, h2_um=h2_um, beta=beta)
    sign = 1.0 if as_printed else -1.0
    num = kappa * v_a * alpha ** 2 * (1 + beta) + sign * kappa * v_a * (1 - beta) - 2 * alpha * pi_a
    den = kappa * (alpha ** 2 * (1 + beta) * (h1_um + h2_um) + (beta - 1) * (h1_um - h2_um))
    return float(num / den)


def speed_large_alpha(v_a: float, pi_a: float, *, h1_um: float, h2_um: float, beta: float,
                      kappa: float, alpha: float) -> float:
    """Eq. S15: v_c ~ v_a/(H1+H2) - 2 pi_a / (kappa alpha (1+beta)(H1+H2))."""
    require_positive(h1_um=h1_um, h2_um=h2_um, beta=beta)
    hs = h1_um + h2_um
    return float(v_a / hs - 2 * pi_a / (kappa * alpha * (1 + beta) * hs))


def front_band_stress(x_um, *, length_um: float, band_width_um: float, stress_pN_per_um: float) -> np.ndarray:
    """The front rectangle's active stress, pN/um: a Gaussian band of width w centred two widths
    behind the front, ``sigma~_xx(x) = -beta_s exp(-((x - (L - 2 w)) / w)^2)`` on [0, L]."""
    x = np.asarray(x_um, float)
    return -stress_pN_per_um * np.exp(-((x - (length_um - 2 * band_width_um)) / band_width_um) ** 2)


def two_rectangle_speeds(*, h1_um: float, h2_um: float, beta: float, length_um: float,
                         band_width_um: float, stress_pN_per_um: float, viscosity_pN_s_per_um: float,
                         friction_Pa_s_per_um: float, n_points: int = 4001) -> dict[str, float]:
    """The speed of the two-rectangle cell (``cellwet theory two-rect``) three ways, um/s.

    The front rectangle carries :func:`front_band_stress`; its boundary terms (v_a, pi_a)
    (:func:`front_boundary_terms`, the trapezoid rule on ``n_points`` points of [0, L]), with
    ``kappa = sqrt(xi / (2 nu))`` and ``alpha = coth(kappa L / 2)``, give

    - ``s14_corrected_um_per_s``: Eq. S14 with the sign slip corrected (:func:`speed_closed_form`);
    - ``s14_as_printed_um_per_s``: Eq. S14 as printed;
    - ``s15_large_alpha_um_per_s``: the large-alpha limit, Eq. S15 (:func:`speed_large_alpha`).

    A value the model has no meaning for (a height, beta, length, width, stress, viscosity or
    friction that is not a finite number > 0) raises :class:`~cellwet.CellwetError` naming it.
    """
    require_positive(h1_um=h1_um, h2_um=h2_um, beta=beta, length_um=length_um, band_width_um=band_width_um,
                     friction_Pa_s_per_um=friction_Pa_s_per_um, viscosity_pN_s_per_um=viscosity_pN_s_per_um,
                     stress_pN_per_um=stress_pN_per_um)
    k = decay_rate(viscosity_pN_s_per_um=viscosity_pN_s_per_um, friction_Pa_s_per_um=friction_Pa_s_per_um)
    alpha = 1 / np.tanh(k * length_um / 2)
    x = np.linspace(0, length_um, n_points)
    stress = front_band_stress(x, length_um=length_um, band_width_um=band_width_um,
                               stress_pN_per_um=stress_pN_per_um)
    va, pa = front_boundary_terms(x, stress, length_um=length_um, viscosity_pN_s_per_um=viscosity_pN_s_per_um,
                                  friction_Pa_s_per_um=friction_Pa_s_per_um)
    kw = dict(h1_um=h1_um, h2_um=h2_um, beta=beta, kappa=k, alpha=alpha)
    return {"s14_corrected_um_per_s": speed_closed_form(va, pa, **kw),
            "s14_as_printed_um_per_s": speed_closed_form(va, pa, as_printed=True, **kw),
            "s15_large_alpha_um_per_s": speed_large_alpha(va, pa, **kw)}


def speed_from_linear_system(v_a: float, pi_a: float, *, h1_um: float, h2_um: float, beta: float,
                             kappa: float, alpha: float) -> tuple[float, float, float]:
    """Solve S12 and the closure ``u1'(0) = beta u2'(0)`` (with S13) for (v_c, C, F) directly,
    an algebra check of S14."""
    require_positive(h1_um=h1_um, h2_um=h2_um, beta=beta)
    a = np.array([[h1_um, 0.5, alpha / (2 * kappa)],
                  [h2_um, 0.5, -alpha / (2 * kappa)],
                  [0.0, -alpha * kappa / 2 * (1 + beta), 0.5 * (1 - beta)]])
    b = np.array([v_a, 0.0, -pi_a])
    v, c, f = np.linalg.solve(a, b)
    return float(v), float(c), float(f)


def speed_finite_differences(stress_fn, *, length_um: float, h1_um: float, h2_um: float, beta: float,
                             viscosity_pN_s_per_um: float, friction_Pa_s_per_um: float,
                             n: int = 2000) -> float:
    """The composite 1D problem solved numerically: u2 on [-L, 0] (no stress), u1 on [0, L]
    (stress ``stress_fn(x)``, x in [0, L]), u2(-L) = H2 v, u1(L) = H1 v, flow conservation (S10),
    force balance (S11) and the closure u1'(0) = beta u2'(0); second-order differences."""
    nu, xi, L = viscosity_pN_s_per_um, friction_Pa_s_per_um, length_um
    h = L / n
    m = n + 1
    iv = 2 * m  # the speed
    rows, cols, vals = [], [], []
    rhs = np.zeros(2 * m + 1)
    xh = (np.arange(n) + 0.5) * h  # half nodes of the front rectangle
    s_half = np.asarray(stress_fn(xh), float)
    eq = 0

    def add(r, c, v):
        rows.append(r)
        cols.append(c)
        vals.append(v)

    for off, stress in ((0, None), (m, s_half)):  # u2 then u1
        for i in range(1, n):
            add(eq, off + i - 1, 2 * nu / h ** 2)
            add(eq, off + i, -4 * nu / h ** 2 - xi)
            add(eq, off + i + 1, 2 * nu / h ** 2)
            if stress is not None:
                rhs[eq] = -(stress[i] - stress[i - 1]) / h
            eq += 1

    def d_left(off):  # derivative at the left node of a block, one-sided
        return [(off, -1.5 / h), (off + 1, 2 / h), (off + 2, -0.5 / h)]

    def d_right(off):
        return [(off + n, 1.5 / h), (off + n - 1, -2 / h), (off + n - 2, 0.5 / h)]

    add(eq, 0, 1.0)
    add(eq, iv, -h2_um)  # u2(-L) = H2 v
    eq += 1
    add(eq, m + n, 1.0)
    add(eq, iv, -h1_um)  # u1(L) = H1 v
    eq += 1
    for c, v in ((n, 1.0), (0, -1.0), (m + n, 1.0), (m, -1.0)):  # S10
        add(eq, c, v)
    eq += 1
    for c, v in d_right(0) + d_right(m):  # S11: u2'(0) - u2'(-L) + u1'(L) - u1'(0) = 0
        add(eq, c, v)
    for c, v in d_left(0) + d_left(m):
        add(eq, c, -v)
    eq += 1
    for c, v in d_left(m):  # closure: u1'(0) - beta u2'(0) = 0
        add(eq, c, v)
    for c, v in d_right(0):
        add(eq, c, -beta * v)
    eq += 1
    a = sparse.csr_matrix((vals, (rows, cols)), shape=(eq, 2 * m + 1))
    sol = spsolve(a.tocsc(), rhs)
    return float(sol[iv])
