"""The time loop and its observers.

The loop only steps the model and hands each step to its observers; everything else (sampling
observables, the blow-up guard, the area watch, steady-state detection, progress, checkpoints)
is an observer. An observer may stop the run by returning a reason, or raise
:class:`SimulationError` with a diagnostic.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cellwet import CellwetError
from cellwet.outputs import atomic_write_bytes
from cellwet.sim import observables as obs
from cellwet.sim.model import CellModel, State, StepInfo


class SimulationError(CellwetError):
    """A run went unstable or left the model's domain; the message says what, when and which limit.
    Raised from :func:`run`, it carries the ``state`` and ``record`` at the stop (else None)."""

    state: "State | None" = None
    record: "RunRecord | None" = None


@dataclass
class Sample:
    t_s: float
    x_c_um: float
    area_um2: float
    effective_height_um: float
    cell_length_um: float
    contact_length_bottom_um: float
    contact_length_top_um: float | None
    stokes_iterations: float
    stokes_residual: float
    max_flow_um_per_s: float
    speed_um_per_s: float = float("nan")


@dataclass
class RunRecord:
    """What a run collected: samples, stop reason, counters."""

    samples: list[Sample] = field(default_factory=list)
    stop_reason: str = ""
    steady: bool = False
    steps: int = 0
    wall_s: float = 0.0
    max_area_drift: float = 0.0
    stokes_iterations_total: int = 0
    stokes_unconverged_steps: int = 0
    # the period (s) of the limit cycle the run settled into, when its steady state is periodic,
    # and the window (s) its means were taken over: whole cycles (of whole face sweeps, if any)
    period_s: float | None = None
    cycle_window_s: float | None = None


class Observer:
    """Base observer: ``every`` steps it sees (model, state, info, record)."""

    every: int = 1

    def start(self, model: CellModel, state: State, record: RunRecord) -> None:
        pass

    def __call__(self, model: CellModel, state: State, info: StepInfo, record: RunRecord) -> str | None:
        return None

    def finish(self, model: CellModel, state: State, record: RunRecord) -> None:
        pass


# the range phi may not leave in a run (:class:`BlowUpGuard`; a checkpoint outside it was not written by one)
PHI_GUARD = (-0.5, 1.5)


class BlowUpGuard(Observer):
    """Stops at the first step where a field is not finite, phi leaves [-0.5, 1.5], the flow
    exceeds ``max_flow_um_per_s`` or the advective CFL number exceeds ``max_cfl``.

    The CFL number is ``max|u| dt / min(dx, dy)``, the fastest flow against the
    narrowest row: on uniform rows that bound is cheap and close; on rows mapped to the faces the
    fastest flow is rarely in the narrowest rows, so there it is the local
    ``max (|u_x| dt/dx + |u_y| dt/dy_j)``, computed only when the cheap bound exceeds the limit."""

    def __init__(self, max_flow_um_per_s: float = 50.0, max_cfl: float = 0.5):
        self.max_flow = max_flow_um_per_s
        self.max_cfl = max_cfl

    def __call__(self, model, state, info, record):
        n = model.numerics
        where = f"at step {state.step} (t = {state.t_s:.4g} s, dt_s = {n.dt_s:g})"
        if not math.isfinite(info.max_speed_um_per_s) or not np.isfinite(state.phi).all():
            raise SimulationError(f"simulation blew up {where}: the flow or phi is not finite; "
                                  "reduce dt_s or check the parameters")
        lo, hi = float(state.phi.min()), float(state.phi.max())
        if lo < PHI_GUARD[0] or hi > PHI_GUARD[1]:
            raise SimulationError(f"simulation blew up {where}: phi left [{PHI_GUARD[0]:g}, {PHI_GUARD[1]:g}] "
                                  f"(min {lo:.3g}, max {hi:.3g}); reduce dt_s")
        if info.max_speed_um_per_s > self.max_flow:
            raise SimulationError(f"simulation blew up {where}: max flow {info.max_speed_um_per_s:.3g}"
                                  f" um/s exceeds the {self.max_flow:g} um/s limit; reduce dt_s")
        g = model.grid
        cfl = info.max_speed_um_per_s * n.dt_s / min(n.dx_um, g.min_row_width)
        if cfl > self.max_cfl and g.y_axis is not None:
            cfl = float((np.abs(state.ux) / g.dx + np.abs(state.uy) / g.row_width[:, None]).max()) * n.dt_s
        if cfl > self.max_cfl:
            raise SimulationError(f"simulation unstable {where}: advective CFL number {cfl:.3g} "
                                  f"exceeds {self.max_cfl:g}; reduce dt_s")
        return None


class AreaWatch(Observer):
    """Tracks the largest relative area drift |int phi - A0| / A0; stops beyond ``limit``."""

    def __init__(self, limit: float = 0.1):
        self.limit = limit

    def __call__(self, model, state, info, record):
        a0 = model.params.area_um2
        drift = abs(info.area_um2 - a0) / a0
        record.max_area_drift = max(record.max_area_drift, drift)
        if drift > self.limit:
            raise SimulationError(
                f"area drifted {100 * drift:.1f}% from A0 = {a0:g} um^2 at step {state.step} "
                f"(t = {state.t_s:.4g} s), beyond the {100 * self.limit:g}% limit; raise "
                "area_stiffness_pN_per_um or reduce dt_s")
        return None


class DomainGuard(Observer):
    """Stops when the cell spreads over nearly the whole periodic box (its front would meet its
    own rear): length > domain_x_um - 4 eps, or the cell reaches the top of a one-substrate box;
    and when the cell is no longer one cell: ``phi > 1/2`` falls into two or more regions (each
    holding at least ``observables.PIECE_MIN_FRACTION`` of it) or none. The observables
    (centre-of-mass speed, H_eff, L) then describe no cell."""

    def __init__(self, every_steps: int):
        self.every = every_steps

    def __call__(self, model, state, info, record):
        g, p = model.grid, model.params
        geo = model.geometry_of(state)
        # the contact lengths too: a completely wetting cell spreads along the face first
        faces = [geo.bottom_y_um] + ([] if geo.top_y_um is None else [geo.top_y_um])
        length = max([obs.cell_length(state.phi, g, geo.chi_cells)]
                     + [obs.contact_length(state.phi, g, y) for y in faces])
        limit = g.lx_um - 4 * p.interface_width_um
        if length > limit:
            raise SimulationError(
                f"the cell spread to {length:.1f} um at t = {state.t_s:.4g} s, beyond "
                f"domain_x_um - 4*eps = {limit:.1f} um (complete wetting or a box too small); "
                "enlarge domain_x_um")
        pieces = obs.count_pieces(state.phi)
        if pieces != 1:
            what = "vanished (no phi > 1/2 left)" if pieces == 0 else f"split into {pieces} pieces"
            raise SimulationError(
                f"the cell {what} at t = {state.t_s:.4g} s (step {state.step}); its speed and "
                "H_eff would describe no cell (when chambers split: "
                "docs/investigations/2026-12-16-chamber-symmetry.md)")
        if geo.top_y_um is None:
            top_rows = state.phi[g.y > min(g.ly_um - p.interface_width_um, g.y[-2]), :]
            if top_rows.max() > 0.5:
                raise SimulationError(f"the cell reached the top of the box at t = {state.t_s:.4g} s; "
                                      "enlarge domain_y_um")
        return None


class Sampler(Observer):
    """Records the observables every ``sample_every_s`` of simulated time."""

    def __init__(self, every_steps: int):
        self.sample_every = every_steps
        self._its = 0
        self._n = 0

    def start(self, model, state, record):
        if not record.samples:
            record.samples.append(take_sample(model, state, StepInfo(area_um2=model.grid.integrate(state.phi)), 0))

    def __call__(self, model, state, info, record):
        record.stokes_iterations_total += info.stokes_iterations
        record.stokes_unconverged_steps += 0 if info.stokes_converged else 1
        self._its += info.stokes_iterations
        self._n += 1
        if state.step % self.sample_every == 0:
            s = take_sample(model, state, info, self._its / max(self._n, 1))
            prev = record.samples[-1]
            if s.t_s > prev.t_s:
                s.speed_um_per_s = (s.x_c_um - prev.x_c_um) / (s.t_s - prev.t_s)
            record.samples.append(s)
            self._its = self._n = 0
        return None


def take_sample(model: CellModel, state: State, info: StepInfo, iterations: float) -> Sample:
    g, geo = model.grid, model.geometry_of(state)
    phi = state.phi
    top = geo.top_y_um
    return Sample(
        t_s=state.t_s,
        x_c_um=obs.centre_of_mass_x(phi, g) + state.frame_offset_um,
        area_um2=g.integrate(phi),
        effective_height_um=obs.effective_height(phi, g, geo.chi_cells),
        cell_length_um=obs.cell_length(phi, g, geo.chi_cells),
        contact_length_bottom_um=obs.contact_length(phi, g, geo.bottom_y_um),
        contact_length_top_um=None if top is None else obs.contact_length(phi, g, top),
        stokes_iterations=iterations,
        stokes_residual=info.stokes_residual,
        max_flow_um_per_s=info.max_speed_um_per_s,
    )


def window_speed(samples: list[Sample], t0: float, t1: float) -> float:
    """Mean centre-of-mass speed between the samples nearest to t0 and t1."""
    ts = np.array([s.t_s for s in samples])
    i0 = int(np.argmin(np.abs(ts - t0)))
    i1 = int(np.argmin(np.abs(ts - t1)))
    if ts[i1] <= ts[i0]:
        return float("nan")
    return (samples[i1].x_c_um - samples[i0].x_c_um) / (ts[i1] - ts[i0])


def steady_window(window_s: float, period_s: float | None) -> float:
    """The steady-state window W: ``window_s``, or with a periodic forcing or a face sweep the
    whole pairs of periods that hold it (at least one pair; within 1%, since a period of whole
    steps may fall short of the nominal one), so that each half holds whole periods."""
    if period_s is None:
        return window_s
    w = max(window_s, 2 * period_s)
    return 2 * period_s * math.ceil(w / (2 * period_s) - 1e-2)


def whole_period_window(window_s: float, elapsed_s: float, period_s: float | None) -> float:
    """The averaging window of a summary: the steady-state rule's window (:func:`steady_window`),
    shortened to the whole pairs of periods that fit in the elapsed time, and to the elapsed time
    itself when not even one pair fits (a run that short has no whole-period halves: its
    ``speed_scatter_um_per_s`` is then not reported, :func:`has_whole_period_halves`)."""
    w = steady_window(window_s, period_s)
    if w <= elapsed_s + 1e-9:
        return w
    if period_s is None:
        return elapsed_s
    pairs = int(elapsed_s / (2 * period_s) + 1e-9)
    return 2 * period_s * pairs if pairs >= 1 else elapsed_s


def has_whole_period_halves(window_s: float, period_s: float | None) -> bool:
    """Whether each half of a summary window holds whole periods (always, without a period)."""
    if period_s is None:
        return True
    ratio = window_s / (2 * period_s)
    return ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6


def detect_period(t_s: np.ndarray, y: np.ndarray, *, max_period_s: float,
                  min_correlation: float = 0.8) -> float | None:
    """The period of a sampled signal, or None when it has no clear one.

    With ``y'`` the signal less its mean on samples ``dt`` apart, the normalised autocorrelation
    ``r(k) = <y'_i y'_{i+k}> / <y'^2>`` (mean over the overlapping samples) is searched after its
    first negative value for peaks at lags up to ``max_period_s`` (and half the record); the
    period is the first peak at least 0.9 times the highest (the fundamental, not a multiple of
    it), refined by a parabola through it, if the highest reaches ``min_correlation``. A monotone
    drift has no negative ``r`` before the lag limit, and noise no peak that high.
    """
    t = np.asarray(t_s, dtype=float)
    yy = np.asarray(y, dtype=float)
    n = len(yy)
    if n < 8 or not np.isfinite(yy).all():
        return None
    yy = yy - yy.mean()
    if not np.any(np.abs(yy) > 1e-12 * max(1.0, float(np.abs(np.asarray(y, float)).max()))):
        return None
    dt = (t[-1] - t[0]) / (n - 1)
    ac = np.correlate(yy, yy, "full")[n - 1:] / np.arange(n, 0, -1)
    ac = ac / ac[0]
    kmax = min(int(max_period_s / dt) + 1, n // 2)
    negative = np.nonzero(ac[:kmax] < 0)[0]
    if not len(negative):
        return None
    lags = np.arange(max(int(negative[0]), 1), kmax)
    peaks = lags[(ac[lags] >= ac[lags - 1]) & (ac[lags] > ac[lags + 1])]
    if not len(peaks) or ac[peaks].max() < min_correlation:
        return None
    # the first peak nearly as high as the highest: the fundamental, not one of its multiples
    k = int(peaks[np.argmax(ac[peaks] >= max(min_correlation, 0.9 * ac[peaks].max()))])
    a, b, c = ac[k - 1], ac[k], ac[k + 1]
    curv = a - 2 * b + c
    return float((k + (0.5 * (a - c) / curv if curv < 0 else 0.0)) * dt)


def cycle_window(period_s: float, unit_s: float | None, *, max_cycles: int = 8,
                 slack: float = 0.1) -> float | None:
    """A window of (nearly) whole cycles of ``period_s`` that is whole ``unit_s`` (a face sweep's
    period) long: ``n unit_s`` for the fewest cycles m <= ``max_cycles`` with
    ``|n unit_s - m period_s| <= slack period_s``; ``period_s`` itself without a unit; None if
    no such window exists. The leftover fraction of a cycle moves a window's mean by at most
    ``slack / m`` of the swing."""
    if unit_s is None:
        return period_s
    for m in range(1, max_cycles + 1):
        n = max(1, round(m * period_s / unit_s))
        if abs(n * unit_s - m * period_s) <= slack * period_s + 1e-9:
            return n * unit_s
    return None


LIMIT_CYCLE_SIGNALS = ("speed_um_per_s", "contact_length_bottom_um", "contact_length_top_um",
                       "effective_height_um")


def limit_cycle(samples: list[Sample], *, max_period_s: float, tol: float, shape_tol: float,
                speed_floor_um_per_s: float, unit_s: float | None = None, min_window_s: float = 0.0
                ) -> tuple[float, float, str] | None:
    """A periodic steady state: ``(period_s, window_s, description)``, or None.

    Over the last ``min(t, 4 max_period_s)`` of samples the period P is the longest one found
    (:func:`detect_period`) in the speed, the contact lengths and H_eff (the contacts of a cell
    rocking between two faces have the fundamental period, its speed half of it). The state is
    periodic-steady when three windows of whole periods fit (:func:`cycle_window`; under a face
    sweep of period ``unit_s`` each window is whole sweeps too; each at least ``min_window_s`` long,
    the fixed rule's half-window, so that a short cycle does not shorten the span over which a
    drift must show) and their means agree as a fixed state's
    half-windows must (:class:`SteadyState`): the centre-of-mass speed over each period to
    ``tol |v| + v_floor``, H_eff and L to ``shape_tol`` relative, each contact length to
    ``shape_tol`` times L, and the change still to come of each mean (:func:`change_to_come`, from
    the three windows' means) within the same tolerance. A drift (a contact still creeping, a
    growing oscillation whose mean moves) fails the means; a transient with no clear period has none.
    """
    if max_period_s <= 0 or len(samples) < 16:
        return None
    t_now = samples[-1].t_s
    span = min(t_now - samples[0].t_s, 4 * max_period_s)
    recent = [s for s in samples if s.t_s >= t_now - span - 1e-9]
    ts = np.array([s.t_s for s in recent])
    periods = []
    for key in LIMIT_CYCLE_SIGNALS:
        vals = [getattr(s, key) for s in recent]
        if any(v is None for v in vals):
            continue
        y = np.array(vals, dtype=float)
        if key == "speed_um_per_s":
            y = y[1:]  # the first sample of a run has no speed
        found = detect_period(ts[-len(y):], y, max_period_s=max_period_s)
        # the face sweep's own signature (its period or a fraction of it) is the plain rule's business
        if found is not None and not (unit_s and round(unit_s / found) >= 1
                                      and abs(unit_s - round(unit_s / found) * found) < 0.05 * found):
            periods.append(found)
    if not periods:
        return None
    P = max(periods)
    W = cycle_window(P, unit_s)
    if W is None or 3 * P > span + 1e-9:
        return None
    W *= max(1, math.ceil(min_window_s / W - 1e-9))  # still whole cycles (and whole sweeps)
    if 3 * W > t_now - samples[0].t_s + 1e-9:
        return None
    bounds = [(t_now - (j + 1) * W, t_now - j * W) for j in range(3)]
    speeds = [window_speed(samples, a, b) for a, b in bounds]
    if not np.isfinite(speeds).all():
        return None
    dv = max(speeds) - min(speeds)
    length = max(samples[-1].cell_length_um, 1e-9)
    changes, to_come = {}, {}
    for key in SHAPE_SIGNALS:  # contacts relative to the cell length, as shape_changes does
        scale = length if key.startswith("contact") else None
        if getattr(samples[-1], key) is None:
            continue
        means = [float(np.mean([getattr(s, key) for s in samples if a < s.t_s <= b + 1e-9])) for a, b in bounds]
        ref = scale if scale is not None else max(abs(means[0]), 1e-9)
        changes[key] = (max(means) - min(means)) / ref
        # means[0] is the latest window: a mean still creeping toward a value of its own is not steady
        to_come[key] = change_to_come((means[1] - means[2]) / ref, (means[0] - means[1]) / ref,
                                      floor=CREEP_FLOOR * shape_tol)
    v = float(np.mean(speeds))
    if not all(np.isfinite(c) for c in changes.values()):  # a window without samples
        return None
    v_tol = tol * abs(v) + speed_floor_um_per_s
    # speeds[0] is the latest window's mean speed, as means[0] below
    v_to_come = change_to_come(speeds[1] - speeds[2], speeds[0] - speeds[1], floor=CREEP_FLOOR * v_tol)
    if (dv > v_tol or v_to_come > v_tol or any(c > shape_tol for c in changes.values())
            or any(c > shape_tol for c in to_come.values())):
        return None
    window = [s.speed_um_per_s for s in samples if s.t_s > t_now - 3 * W + 1e-9]
    amplitude = float(np.nanmax(window) - np.nanmin(window))
    contacts = max([changes[k] for k in ("contact_length_bottom_um", "contact_length_top_um") if k in changes]
                   or [0.0])
    over = "three periods" if W == P else f"three windows of {W:g} s"
    return P, W, (f"steady (periodic, period {P:.1f} s): over the last {over} the mean speed "
               f"changed {dv:.2e} um/s (the speed's peak-to-peak over them {amplitude:.2e} um/s), H_eff "
               f"{100 * changes['effective_height_um']:.3f}%, length {100 * changes['cell_length_um']:.3f}%, "
               f"contacts {100 * contacts:.3f}% of the length (tol {tol:g}, shape {shape_tol:g})")


class SteadyState(Observer):
    """Stops when speed and shape are steady: the mean speeds of three consecutive half-windows
    (the last 1.5 W) agree to ``tol |v| + v_floor`` step by step, and over the last W H_eff and L
    change by less than ``shape_tol`` relative (default ``tol``) and each contact length by less
    than ``shape_tol`` times L. For an oscillating protrusion
    or a face sweep the halves are whole periods (``CellModel.averaging_period_s``).

    A slow approach is not a steady state: the speed and each shape quantity must also have
    little change still to come by :func:`change_to_come` (within the same tolerances), estimated
    for the speed from the three half-windows and for the shape from its change over the last W
    and over the W before (so the rule waits for 2 W). A contact that creeps at a nearly constant rate just
    under the limit (an 8 um chamber's top contact at ``accurate``, 5.15 -> 4.68 um over 1300 s on
    its way to letting go of the face, was called steady at 580.5 s) has no end in sight and does
    not pass; one whose changes shrink by half per window passes as before.

    Three halves, not two: a run whose speed oscillates with a period near W can show two equal
    halves on its way through an extremum (a symmetric chamber at ``draft`` was called steady at
    124 s while its speed over successive windows went 0.17 -> 0.09 -> 0.14 um/s).

    With ``max_period_s > 0`` (``Numerics.steady_max_period_s``), every tenth check also asks
    :func:`limit_cycle` whether the run settled into a limit cycle (a 5 um chamber's cell rocks
    between its faces with a 41 s period at ``standard``): then ``record.period_s`` and
    ``record.cycle_window_s`` are set and the summary averages over whole pairs of that window."""

    def __init__(self, window_s: float, tol: float, every_steps: int,
                 speed_floor_um_per_s: float = 2e-5, shape_tol: float | None = None,
                 max_period_s: float = 0.0):
        self.window = window_s
        self.tol = tol
        self.shape_tol = tol if shape_tol is None else shape_tol
        self.every = every_steps
        self.floor = speed_floor_um_per_s
        self.max_period = max_period_s
        # set again by start() from the model (a rule used without start() looks for no cycle)
        self.unit: float | None = None
        self._cycles = False
        self._checks = 0

    def start(self, model, state, record):
        self.window = steady_window(self.window, model.averaging_period_s)
        # a limit cycle counts for a cell under steady forcing: an oscillating protrusion's
        # response has the forcing's period (the halves above hold whole ones), a static drop no
        # speed; under a face sweep the windows are whole sweeps
        self.unit = model.averaging_period_s
        self._cycles = (self.max_period > 0 and not model.params.oscillation_period_s
                        and model.params.active)
        self._checks = 0

    def __call__(self, model, state, info, record):
        t = state.t_s
        w = self.window
        if t < 1.5 * w + 1e-9 or len(record.samples) < 6:
            return None
        v0 = window_speed(record.samples, t - 1.5 * w, t - w)
        v1 = window_speed(record.samples, t - w, t - w / 2)
        v2 = window_speed(record.samples, t - w / 2, t)
        if not np.isfinite([v0, v1, v2]).all():  # a half-window without two samples
            return None
        past = _sample_at(record.samples, t - w)
        before = _sample_at(record.samples, t - 2 * w) if t >= 2 * w - 1e-9 else None
        now = record.samples[-1]
        dv = max(abs(v2 - v1), abs(v1 - v0))
        changes, to_come = shape_changes(before, past, now, floor=CREEP_FLOOR * self.shape_tol)
        st = self.shape_tol
        dh, dl = changes["effective_height_um"], changes["cell_length_um"]
        dc = max([changes[k] for k in changes if k.startswith("contact")] or [0.0])
        v_tol = self.tol * abs(v2) + self.floor
        v_to_come = change_to_come(v1 - v0, v2 - v1, floor=CREEP_FLOOR * v_tol)
        if (dv <= v_tol and v_to_come <= v_tol and all(c <= st for c in changes.values())
                and before is not None and all(c <= st for c in to_come.values())):
            record.steady = True
            return (f"steady: over the last {1.5 * w:g} s the speed of three half-windows changed "
                    f"{dv:.2e} um/s, over {w:g} s H_eff {100 * dh:.3f}%, length {100 * dl:.3f}%, "
                    f"contacts {100 * dc:.3f}% of the length, at most {100 * max(to_come.values()):.3f}% "
                    f"still to come (tol {self.tol:g}, shape {st:g})")
        self._checks += 1
        if self._cycles and self._checks % 10 == 0:  # every 10th check: ~5 s of model time
            found = limit_cycle(record.samples, max_period_s=self.max_period, tol=self.tol,
                                shape_tol=st, speed_floor_um_per_s=self.floor, unit_s=self.unit,
                                min_window_s=w / 2)
            if found is not None:
                record.steady = True
                record.period_s, record.cycle_window_s = found[0], found[1]
                return found[2]
        return None


SHAPE_SIGNALS = ("effective_height_um", "cell_length_um", "contact_length_bottom_um", "contact_length_top_um")
# a change per window below this fraction of the shape tolerance passes whatever its trend: a creep
# that slow moves a contact by under 0.1 shape_tol L per window (0.1 um over 100 windows at standard)
CREEP_FLOOR = 0.1


def change_to_come(d_prev: float, d_last: float, *, floor: float = 0.0) -> float:
    r"""The change still to come of a quantity that changed by ``d_prev`` and then by ``d_last``
    over two consecutive equal windows, if it approaches its steady value geometrically.

    With :math:`q(t) = q_\infty + a\,r^{t/W}` the changes over consecutive windows shrink by the
    ratio :math:`r = d_{last} / d_{prev}`, and what remains after the last one is Aitken's
    extrapolation

    .. math:: |q_\infty - q(t)| = |d_{last}|\,\frac{r}{1 - r}, \qquad 0 < r < 1.

    A change that does not slow (:math:`r \ge 1`: a creep at a constant rate, or a growth) has
    no end in sight: ``inf``. One that reverses (:math:`r \le 0`: noise, a swing) is bounded by
    the last change, ``|d_last|``, as is a change below ``floor`` whatever its trend.
    """
    a = abs(d_last)
    if a <= floor or d_prev == 0.0 or d_last * d_prev <= 0.0:
        return a
    r = d_last / d_prev
    return float("inf") if r >= 1.0 else a * r / (1.0 - r)


def shape_changes(before: Sample | None, past: Sample, now: Sample, *, floor: float
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """The shape's change over the last window (``past`` -> ``now``) and the change still to come
    (:func:`change_to_come`, with the window before, ``before`` -> ``past``; none without it), per
    quantity of :data:`SHAPE_SIGNALS`: H_eff and L relative to themselves, the contact lengths
    relative to the cell length (a chamber cell can hold its speed and H_eff while one contact
    still creeps: a 7 um chamber's top contact shrank 6.8 -> 3.0 um over 270 s at a steady-looking
    speed), so that a vanishing contact does not block the stop."""
    scale = max(now.cell_length_um, 1e-9)
    changes, to_come = {}, {}
    for key in SHAPE_SIGNALS:
        q_now, q_past = getattr(now, key), getattr(past, key)
        if q_now is None or q_past is None:
            continue
        ref = scale if key.startswith("contact") else max(abs(q_now), 1e-9)
        d_last = (q_now - q_past) / ref
        changes[key] = abs(d_last)
        q_before = None if before is None else getattr(before, key)
        if q_before is not None:
            to_come[key] = change_to_come((q_past - q_before) / ref, d_last, floor=floor)
    return changes, to_come


def _sample_at(samples: list[Sample], t: float) -> Sample:
    ts = np.array([s.t_s for s in samples])
    return samples[int(np.argmin(np.abs(ts - t)))]


class Progress(Observer):
    """Prints a progress line to stderr every ``interval_s`` of wall time."""

    def __init__(self, interval_s: float = 10.0, stream=None, label: str = ""):
        self.interval = interval_s
        self.stream = stream or sys.stderr
        self.label = label
        self.every = 10

    def start(self, model, state, record):
        self._t0 = time.perf_counter()
        self._last = self._t0
        self._t_sim0 = state.t_s

    def __call__(self, model, state, info, record):
        now = time.perf_counter()
        if now - self._last >= self.interval:
            self._last = now
            tmax = model.numerics.max_time_s
            rate = (state.t_s - self._t_sim0) / max(now - self._t0, 1e-9)
            eta = (tmax - state.t_s) / rate if rate > 0 else float("inf")
            s = record.samples[-1] if record.samples else None
            v = f" v={s.speed_um_per_s:.4g} um/s H_eff={s.effective_height_um:.3g} um" if s else ""
            print(f"{self.label}t={state.t_s:.1f}/{tmax:g} s step {state.step}{v} "
                  f"(at most {eta:.0f} s left)", file=self.stream, flush=True)
        return None


class Checkpoint(Observer):
    """Writes the state and samples every ``interval_s`` of simulated time to one NPZ file
    (atomically), so an interrupted run resumes from it."""

    def __init__(self, path: Path, every_steps: int):
        self.path = Path(path)
        self.every = every_steps

    def __call__(self, model, state, info, record):
        if state.step % self.every == 0:
            save_checkpoint(self.path, state, record,
                            settings={"params": model.params.to_dict(), "numerics": model.numerics.to_dict()})
        return None


def save_checkpoint(path: Path, state: State, record: RunRecord, *, settings: dict | None = None) -> None:
    """The state and samples, and ``settings`` (the run's ``params`` and ``numerics``, which a
    resume checks against its own: :func:`checkpoint_settings`)."""
    import io
    import json
    from dataclasses import asdict

    buf = io.BytesIO()
    meta = {"t_s": state.t_s, "step": state.step, "frame_offset_um": state.frame_offset_um,
            "x_c_lab_um": state.x_c_lab_um, "sweep_step": state.sweep_step,
            "samples": [asdict(s) for s in record.samples], "max_area_drift": record.max_area_drift}
    if settings is not None:
        meta["settings"] = settings
    np.savez_compressed(buf, phi=state.phi, ux=state.ux, uy=state.uy, meta=json.dumps(meta, default=str))
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: Path) -> tuple[State, RunRecord, dict | None]:
    """The state, the samples and the ``settings`` (None for a checkpoint written without them, by
    an earlier release), from one read of the file."""
    import json

    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        state = State(z["phi"], z["ux"], z["uy"], meta["t_s"], meta["step"], meta["frame_offset_um"],
                      meta.get("x_c_lab_um"), meta.get("sweep_step", 0))
    rec = RunRecord(samples=[Sample(**s) for s in meta["samples"]],
                    max_area_drift=meta["max_area_drift"])
    settings = meta.get("settings")
    return state, rec, settings if isinstance(settings, dict) else None


def checkpoint_settings(path: Path) -> dict | None:
    """The ``params`` and ``numerics`` a checkpoint was written with (None for one written
    without them, by an earlier release)."""
    return read_checkpoint(path)[2]


def load_checkpoint(path: Path) -> tuple[State, RunRecord]:
    """The state and samples of a checkpoint (:func:`read_checkpoint` without its settings)."""
    return read_checkpoint(path)[:2]


def default_observers(model: CellModel, *, progress: bool = False, checkpoint: Path | None = None,
                      checkpoint_every_s: float = 20.0, label: str = "") -> list[Observer]:
    n = model.numerics
    every = max(1, int(round(n.sample_every_s / n.dt_s)))
    obsv: list[Observer] = [BlowUpGuard(), AreaWatch(), Sampler(every), DomainGuard(every),
                            SteadyState(n.steady_window_s, n.steady_tol, every,
                                        speed_floor_um_per_s=n.steady_speed_floor_um_per_s,
                                        shape_tol=n.steady_shape_tol, max_period_s=n.steady_max_period_s)]
    if progress:
        obsv.append(Progress(label=label))
    if checkpoint is not None:
        obsv.append(Checkpoint(checkpoint, max(1, int(round(checkpoint_every_s / n.dt_s)))))
    return obsv


def run(model: CellModel, state: State | None = None, observers: list[Observer] | None = None,
        record: RunRecord | None = None) -> tuple[State, RunRecord]:
    """Step the model until an observer stops it or ``max_time_s`` is reached."""
    state = state if state is not None else model.initial_state()
    record = record if record is not None else RunRecord()
    observers = observers if observers is not None else default_observers(model)
    t0 = time.perf_counter()
    for o in observers:
        o.start(model, state, record)
    tmax = model.numerics.max_time_s
    dt = model.numerics.dt_s
    reason = ""
    try:
        while not reason:
            if state.t_s + 0.5 * dt > tmax:
                reason = f"time limit max_time_s = {tmax:g} s reached before steady state"
                break
            state, info = model.step(state)
            for o in observers:
                if state.step % o.every == 0:
                    r = o(model, state, info, record)
                    if r and not reason:
                        reason = r
    except SimulationError as exc:
        reason = str(exc)
        exc.state, exc.record = state, record
        raise
    finally:
        record.stop_reason = reason
        record.steps = state.step
        record.wall_s += time.perf_counter() - t0
    for o in observers:
        o.finish(model, state, record)
    return state, record
