"""The steady-state rule's periodic route: a limit cycle whose means over three whole periods
agree is a steady state; a drift, a transient or a growing mean is not."""

import numpy as np
import pytest

from cellwet.sim.run import Sample, detect_period, limit_cycle

RULE = dict(max_period_s=60.0, tol=2e-3, shape_tol=5e-4, speed_floor_um_per_s=2e-4)


def _samples(t_end_s=300.0, dt_s=0.5, *, v=0.23, period_s=41.3, speed_amp=1e-3, contact_amp=0.5,
             contact_drift_um_per_s=0.0, speed_drift_per_s=0.0):
    """A cell rocking between two faces: the contacts swing in antiphase with the period, its
    speed (the x of its centre) at twice that frequency, as in a 5 um chamber at `standard`."""
    t = np.arange(0.0, t_end_s + 1e-9, dt_s)
    w = 2 * np.pi / period_s
    # x(t) = int v(t) dt with v = v0 (1 + drift t) + a sin(2 w t)
    x = v * (t + 0.5 * speed_drift_per_s * t ** 2) - speed_amp / (2 * w) * np.cos(2 * w * t)
    out = []
    for i, ti in enumerate(t):
        s = Sample(t_s=float(ti), x_c_um=float(x[i]), area_um2=120.0, effective_height_um=4.567,
                   cell_length_um=25.0,
                   contact_length_bottom_um=float(18.45 + contact_amp * np.sin(w * ti) + contact_drift_um_per_s * ti),
                   contact_length_top_um=float(18.45 - contact_amp * np.sin(w * ti)),
                   stokes_iterations=5.0, stokes_residual=1e-3, max_flow_um_per_s=1.0)
        if i:
            s.speed_um_per_s = float((x[i] - x[i - 1]) / dt_s)
        out.append(s)
    return out


def test_period_of_a_sine_is_found_to_a_tenth_of_a_sample():
    t = np.arange(0, 240, 0.5)
    assert detect_period(t, np.sin(2 * np.pi * t / 41.3), max_period_s=60) == pytest.approx(41.3, abs=0.05)


def test_a_monotone_drift_and_white_noise_have_no_period():
    t = np.arange(0, 240, 0.5)
    assert detect_period(t, 0.01 * t, max_period_s=60) is None
    noise = np.random.default_rng(3).standard_normal(len(t))
    assert detect_period(t, noise, max_period_s=60) is None


def test_a_period_longer_than_the_limit_is_not_claimed():
    t = np.arange(0, 400, 0.5)
    assert detect_period(t, np.sin(2 * np.pi * t / 90.0), max_period_s=60) is None


def test_a_rocking_cell_is_periodic_steady_with_the_contacts_fundamental_period():
    found = limit_cycle(_samples(), **RULE)
    assert found is not None
    period, window, text = found
    assert window == period
    assert period == pytest.approx(41.3, abs=0.1)  # the contacts' period, not the speed's half
    assert "periodic" in text


def test_a_contact_still_creeping_is_not_steady():
    # 0.01 um/s over 41 s periods: 0.41 um per period against shape_tol * L = 0.0125 um
    assert limit_cycle(_samples(contact_drift_um_per_s=0.01), **RULE) is None


def test_a_mean_speed_still_rising_is_not_steady():
    # +0.1% per 10 s: the three period means differ by 0.8% against tol 0.2%
    assert limit_cycle(_samples(speed_drift_per_s=1e-4), **RULE) is None


def test_three_periods_must_fit_in_the_record():
    assert limit_cycle(_samples(t_end_s=110.0), **RULE) is None


def test_limit_cycle_is_off_when_max_period_is_zero():
    assert limit_cycle(_samples(), **{**RULE, "max_period_s": 0.0}) is None


def test_the_fundamental_period_is_taken_not_a_multiple_when_the_swing_grows():
    # a 17.6 s swing growing 3% per period (a 7 um chamber's cell after it let go of the top face)
    t = np.arange(0, 240, 0.5)
    y = np.exp(0.0017 * t) * np.sin(2 * np.pi * t / 17.6)
    assert detect_period(t, y, max_period_s=60) == pytest.approx(17.6, abs=0.1)


def test_under_a_face_sweep_the_windows_are_whole_sweeps_of_nearly_whole_cycles():
    from cellwet.sim.run import cycle_window
    assert cycle_window(41.3, 10.0) == 40.0  # one cycle, 1.3 s (3% of it) short
    assert cycle_window(17.6, 10.0) == 70.0  # four cycles (70.4 s)
    assert cycle_window(41.3, None) == 41.3
    found = limit_cycle(_samples(), **RULE, unit_s=10.0)
    assert found is not None and found[1] == 40.0


def test_the_face_sweeps_own_period_is_not_taken_for_a_limit_cycle():
    # a swept cell whose contacts swing only with the 10 s sweep: not a limit cycle of the model
    assert limit_cycle(_samples(period_s=10.0), **RULE, unit_s=10.0) is None
    assert limit_cycle(_samples(period_s=10.0), **RULE) is not None


def test_a_short_cycle_does_not_shorten_the_span_a_drift_must_show_over():
    # a 6 s cycle whose contact creeps 1e-3 um/s: over three 6 s windows the creep is 0.012 um
    # (under shape_tol * L = 0.0125 um), over three windows of whole cycles >= 10 s (the fixed rule's
    # half-window) it is 0.024 um, and the fixed rule itself would see 0.02 um over its 20 s
    creeping = _samples(period_s=6.0, contact_drift_um_per_s=1e-3)
    # without the floor on the window the means pass, but a creep that does not slow has a change
    # still to come without end (change_to_come); with the floor the means fail as well
    assert limit_cycle(creeping, **RULE) is None
    assert limit_cycle(creeping, **RULE, min_window_s=10.0) is None
    assert limit_cycle(_samples(period_s=6.0), **RULE, min_window_s=10.0)[1] == pytest.approx(12.0, abs=0.1)


def test_the_steady_observer_records_a_limit_cycle_and_its_window():
    from types import SimpleNamespace

    from cellwet.sim.run import RunRecord, SteadyState
    model = SimpleNamespace(averaging_period_s=None,
                            params=SimpleNamespace(oscillation_period_s=None, active=True))
    rule = SteadyState(20.0, 2e-3, 1, shape_tol=5e-4, max_period_s=60.0)
    record = RunRecord()
    samples = _samples(t_end_s=400.0)
    rule.start(model, None, record)
    reason = None
    for s in samples:
        record.samples.append(s)
        reason = rule(model, SimpleNamespace(t_s=s.t_s), None, record)
        if reason:
            break
    assert record.steady and reason.startswith("steady (periodic")
    # found as soon as three cycles fit, from a record of about four: to 1% (a long record: 0.1 s)
    assert record.period_s == pytest.approx(41.3, rel=0.01) and record.cycle_window_s == record.period_s
    assert record.samples[-1].t_s < 300.0  # found within a few cycles of the first three


def test_an_oscillating_protrusion_is_left_to_the_whole_period_halves():
    from types import SimpleNamespace

    from cellwet.sim.run import RunRecord, SteadyState
    model = SimpleNamespace(averaging_period_s=20.0,
                            params=SimpleNamespace(oscillation_period_s=20.0, active=True))
    rule = SteadyState(20.0, 2e-3, 1, shape_tol=5e-4, max_period_s=60.0)
    record = RunRecord()
    rule.start(model, None, record)
    for s in _samples(t_end_s=400.0, contact_amp=0.5, period_s=41.3):
        record.samples.append(s)
        rule(model, SimpleNamespace(t_s=s.t_s), None, record)
    assert record.period_s is None


def test_a_mean_speed_rising_just_under_the_tolerance_is_not_periodic_steady():
    """A rocking cell whose mean speed rises at a constant rate: at 2e-5 /s the three window means
    differ by less than the speed tolerance (the old rule called it periodic-steady), but a rise
    that does not slow has no end in sight (change_to_come), as in the fixed rule."""
    assert limit_cycle(_samples(), **RULE) is not None
    for drift in (2e-5, 3e-5):
        assert limit_cycle(_samples(speed_drift_per_s=drift), **RULE) is None
