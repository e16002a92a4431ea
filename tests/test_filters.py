"""Discrete filters (cubli_drake.filters): paper 000 eq. (21), frequency response measured
on the Drake systems, timing, channels, steady-state start and input validation."""

import math

import numpy as np
import pytest
import scipy.signal
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from cubli_drake.filters import (
    design_butterworth,
    design_lowpass_first_order,
    make_butterworth,
    make_filter,
    make_lowpass_first_order,
    set_steady_state,
)

FS = 200.0  # Hz, paper 000 section 3.4
T = 1.0 / FS
MINUS_3DB = 20 * math.log10(1 / math.sqrt(2))  # -3.0103 dB

# Paper 000 eq. (21), as printed.
PAPER_BWF_B = [0.207, 0.413, 0.207]
PAPER_BWF_A = [1.0, -0.369, 0.196]
PAPER_LPF_ALPHA = 0.4424  # y[k] = 0.4424 u[k] + 0.5576 y[k-1] (the printed 1/(0.4424 z + 0.5576) is unstable)


def simulate(filt, source, n_samples, setup=None):
    """Run source -> filt, log y every T; returns (times, data) with n_samples columns."""
    builder = DiagramBuilder()
    src = builder.AddSystem(source)
    builder.AddSystem(filt)
    builder.Connect(src.get_output_port(0), filt.get_input_port(0))
    logger = LogVectorOutput(filt.GetOutputPort("y"), builder, publish_period=T)
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    if setup is not None:
        setup(filt, context)
    sim.AdvanceTo((n_samples - 0.5) * T)
    log = logger.FindLog(context)
    assert log.sample_times().size == n_samples
    return log.sample_times(), log.data()


def sines(freqs_hz, amplitudes=None, phases=None):
    n = len(freqs_hz)
    amplitudes = np.ones(n) if amplitudes is None else np.asarray(amplitudes, float)
    phases = np.zeros(n) if phases is None else np.asarray(phases, float)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    return Sine(amplitudes, w, phases), (lambda t: amplitudes[:, None] * np.sin(w[:, None] * t + phases[:, None]))


def fitted_amplitude(t, y, f_hz):
    """Least-squares amplitude of y = p sin(w t) + q cos(w t)."""
    w = 2 * np.pi * f_hz
    M = np.column_stack([np.sin(w * t), np.cos(w * t)])
    (p, q), *_ = np.linalg.lstsq(M, y, rcond=None)
    return math.hypot(p, q)


# --- coefficients against paper 000 eq. (21) --------------------------------------


def test_butterworth_reproduces_paper000_eq21():
    b, a = design_butterworth(40.0, FS, order=2)
    np.testing.assert_allclose(b, [0.20657, 0.41314, 0.20657], atol=1e-5)
    np.testing.assert_allclose(a, [1.0, -0.36953, 0.19582], atol=1e-5)
    # To 3 decimals: every coefficient within one unit of the printed third decimal.
    # The largest gap is a1 (5.3e-4): -0.36953 rounds to -0.370, the paper has -0.369.
    assert np.max(np.abs(b - PAPER_BWF_B)) < 5e-4
    assert np.max(np.abs(a - PAPER_BWF_A)) < 1e-3
    assert np.argmax(np.abs(np.r_[b, a] - np.r_[PAPER_BWF_B, PAPER_BWF_A])) == 4  # a1


def test_first_order_rc_design_against_paper000_eq21():
    """The RC design is 0.4399, not the paper's 0.4424; RC rounded to 6.3 ms gives it."""
    b, a = design_lowpass_first_order(25.0, FS, method="rc")
    alpha = b[0]
    assert b.shape == (1,) and a.shape == (2,)
    np.testing.assert_allclose(a, [1.0, alpha - 1.0], atol=1e-15)
    assert alpha == pytest.approx(T / (1 / (2 * math.pi * 25.0) + T), abs=1e-15)
    assert alpha == pytest.approx(0.43990, abs=1e-5)
    # Honest: it does not give 0.4424 to 3 decimals (0.440 vs 0.442) ...
    assert 2e-3 < abs(alpha - PAPER_LPF_ALPHA) < 3e-3
    assert round(alpha, 3) != round(PAPER_LPF_ALPHA, 3)
    # ... but with RC rounded to 6.3 ms it does (0.44248, off by 7.8e-5).
    alpha_63 = T / (6.3e-3 + T)
    assert abs(alpha_63 - PAPER_LPF_ALPHA) < 1e-4
    assert math.floor(alpha_63 * 1e4) / 1e4 == PAPER_LPF_ALPHA  # 0.4424 truncated


def test_no_standard_single_tap_design_gives_0_4424():
    """The designs the filters module docstring rules out, with the values it quotes."""
    w = 2 * math.pi * 25.0 * T  # rad per sample
    wp = 2 * FS * math.tan(w / 2) * T  # prewarped w_c T
    c = math.cos(w)
    designs = {
        "rc / backward Euler": (w / (1 + w), 0.4399),
        "matched / impulse invariant": (1 - math.exp(-w), 0.5441),
        "prewarped rc": (wp / (1 + wp), 0.4531),
        "exact -3 dB single tap": (c - 1 + math.sqrt(c * c - 4 * c + 3), 0.5266),
    }
    for name, (alpha, quoted) in designs.items():
        assert alpha == pytest.approx(quoted, abs=5e-5), name
        assert abs(alpha - PAPER_LPF_ALPHA) > 2e-3, name
    # The exact -3 dB single tap really is -3 dB at 25 Hz.
    alpha = designs["exact -3 dB single tap"][0]
    _, h = scipy.signal.freqz([alpha], [1, alpha - 1], worN=[25.0], fs=FS)
    assert 20 * np.log10(abs(h[0])) == pytest.approx(MINUS_3DB, abs=1e-9)


def test_paper_lpf_as_printed_is_rejected_as_unstable():
    with pytest.raises(ValueError, match=r"a: .*poles \[-1\.26.*outside the unit circle"):
        make_filter([1.0], [0.4424, 0.5576], FS)
    # Read as intended it is a stable, unit-DC-gain low pass.
    filt = make_filter([PAPER_LPF_ALPHA], [1.0, PAPER_LPF_ALPHA - 1.0], FS)
    assert filt.GetOutputPort("y").size() == 1


def test_designs_have_unit_dc_gain_and_3db_at_cutoff():
    for b, a in [
        design_butterworth(40.0, FS),
        design_butterworth(10.0, FS, order=4),
        design_lowpass_first_order(25.0, FS),
        design_lowpass_first_order(25.0, FS, method="rc"),
    ]:
        assert np.sum(b) / np.sum(a) == pytest.approx(1.0, abs=1e-12)
    for (b, a), fc in [
        (design_butterworth(40.0, FS), 40.0),
        (design_butterworth(10.0, FS, order=4), 10.0),
        (design_lowpass_first_order(25.0, FS), 25.0),
    ]:
        _, h = scipy.signal.freqz(b, a, worN=[fc], fs=FS)
        assert 20 * np.log10(abs(h[0])) == pytest.approx(MINUS_3DB, abs=1e-9)


# --- the Drake systems: frequency response measured by simulation ---------------


CASES = {
    "butterworth2_40Hz": (lambda n: make_butterworth(40.0, FS, size=n), design_butterworth(40.0, FS), 40.0),
    "lowpass1_bilinear_25Hz": (
        lambda n: make_lowpass_first_order(25.0, FS, size=n),
        design_lowpass_first_order(25.0, FS),
        25.0,
    ),
    "lowpass1_rc_25Hz": (
        lambda n: make_lowpass_first_order(25.0, FS, size=n, method="rc"),
        design_lowpass_first_order(25.0, FS, method="rc"),
        25.0,
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_measured_frequency_response_matches_design(case):
    make, (b, a), fc = CASES[case]
    freqs = np.array([1.0, 10.0, fc, 50.0, 75.0, 95.0])  # Hz, one channel each
    source, _ = sines(freqs)
    filt = make(len(freqs))
    assert filt.get_name() == case
    t, y = simulate(filt, source, n_samples=400)
    steady = slice(100, None)  # poles |z| <= 0.56: the start-up transient is < 1e-25 by then
    measured = np.array([fitted_amplitude(t[steady], y[i, steady], f) for i, f in enumerate(freqs)])
    _, h = scipy.signal.freqz(b, a, worN=freqs, fs=FS)
    np.testing.assert_allclose(measured, np.abs(h), atol=1e-3)
    gain_db = 20 * np.log10(measured[2])
    if case == "lowpass1_rc_25Hz":  # the single-tap RC form is not -3 dB at its "cut-off"
        assert gain_db == pytest.approx(-4.306, abs=0.01)
    else:
        assert gain_db == pytest.approx(-3.01, abs=0.05)


def test_dc_gain_is_one_from_zero_state():
    filt = make_butterworth(40.0, FS, size=2)
    t, y = simulate(filt, ConstantVectorSource([2.0, -0.5]), n_samples=60)
    np.testing.assert_allclose(y[:, -1], [2.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(y[:, 0], 0.0)  # zero initial state: a start-up transient


# --- timing ---------------------------------------------------------------------


@pytest.mark.parametrize("case", sorted(CASES))
def test_timing_state_update_and_feedthrough_see_the_same_sample(case):
    """y[k] = C x[k] + D u[k], x[k+1] = A x[k] + B u[k] with u[k] = u(kT): the output is
    scipy's lfilter of the samples, held on (t_k, t_k+1], so the log at t_k+1 is y[k]."""
    make, (b, a), _ = CASES[case]
    source, u_of_t = sines([13.0], phases=[0.3])  # 13 Hz: not commensurate with 200 Hz
    t, y = simulate(make(1), source, n_samples=40)
    expected = scipy.signal.lfilter(b, a, u_of_t(t)[0])
    assert y[0, 0] == 0.0  # before the first sample is taken
    np.testing.assert_allclose(y[0, 1:], expected[:-1], atol=1e-12)
    # The same sample reaches the feed-through: b0 != 0, so any mismatch shows.
    assert abs(b[0]) > 0.2
    assert np.max(np.abs(y[0, 1:] - expected[1:])) > 0.1  # no "zero-delay" reading


@pytest.mark.parametrize(
    "b, a",
    [([0.3], [1.0, -0.7]), ([0.0, 0.3], [1.0, -0.7]), ([0.25, 0.5, 0.25], [1.0]), ([1.0, 2.0, 0.5], [2.0, -0.4])],
    ids=["single_tap", "delayed", "fir", "long_b_unnormalised"],
)
def test_timing_coefficients_in_powers_of_z_inverse(b, a):
    """(b, a) of unequal length mean what lfilter means (tf2ss alone would pad b at the front)."""
    source, u_of_t = sines([13.0], phases=[0.3])
    t, y = simulate(make_filter(b, a, FS), source, n_samples=30)
    np.testing.assert_allclose(y[0, 1:], scipy.signal.lfilter(b, a, u_of_t(t)[0])[:-1], atol=1e-12)


def test_timing_output_is_held_between_samples():
    b, a = design_butterworth(40.0, FS)
    builder = DiagramBuilder()
    source, u_of_t = sines([13.0], phases=[0.3])
    src = builder.AddSystem(source)
    filt = builder.AddSystem(make_filter(b, a, FS))
    builder.Connect(src.get_output_port(0), filt.get_input_port(0))
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    expected = scipy.signal.lfilter(b, a, u_of_t(np.arange(10) * T)[0])
    for k in range(10):
        for frac in (0.25, 0.75):
            sim.AdvanceTo((k + frac) * T)
            y = filt.GetOutputPort("y").Eval(filt.GetMyContextFromRoot(context))
            assert y[0] == pytest.approx(expected[k], abs=1e-12), (k, frac)


def test_timing_without_hold_has_no_delay_at_the_samples():
    b, a = design_butterworth(40.0, FS)
    source, u_of_t = sines([13.0], phases=[0.3])
    t, y = simulate(make_filter(b, a, FS, hold_input=False), source, n_samples=40)
    np.testing.assert_allclose(y[0], scipy.signal.lfilter(b, a, u_of_t(t)[0]), atol=1e-12)


# --- channels, structure ---------------------------------------------------------


def test_channels_are_independent():
    b, a = design_butterworth(40.0, FS)
    freqs, amps, phases = [3.0, 31.0, 77.0], [1.0, 0.2, 5.0], [0.0, 1.0, -2.0]
    source, u_of_t = sines(freqs, amps, phases)
    t, y = simulate(make_filter(b, a, FS, size=3), source, n_samples=60)
    u = u_of_t(t)
    for i in range(3):
        np.testing.assert_allclose(y[i, 1:], scipy.signal.lfilter(b, a, u[i])[:-1], atol=1e-12)
    # Zero on one channel stays zero while the others move.
    source, _ = sines(freqs, [1.0, 0.0, 5.0], phases)
    t, y = simulate(make_filter(b, a, FS, size=3), source, n_samples=60)
    assert np.all(y[1] == 0.0) and np.max(np.abs(y[0])) > 0.5 and np.max(np.abs(y[2])) > 0.3


def test_structure_names_ports_and_period():
    filt = make_butterworth(40.0, FS, size=3, name="gyro_filter")
    assert filt.get_name() == "gyro_filter"
    assert sorted(s.get_name() for s in filt.GetSystems()) == ["lti", "zoh"]
    assert filt.get_input_port(0).get_name() == "u" and filt.GetInputPort("u").size() == 3
    assert filt.get_output_port(0).get_name() == "y" and filt.GetOutputPort("y").size() == 3
    lti = filt.GetSubsystemByName("lti")
    assert lti.time_period() == T
    A = lti.A()
    assert A.shape == (6, 6)
    np.testing.assert_array_equal(A[:2, 2:], 0.0)  # block diagonal: channels do not mix
    assert make_lowpass_first_order(25.0, FS).get_name() == "lowpass1_bilinear_25Hz"
    assert sorted(s.get_name() for s in make_filter([1.0], [1.0, -0.5], FS, hold_input=False).GetSystems()) == ["lti"]


# --- steady-state start ----------------------------------------------------------


@pytest.mark.parametrize("hold_input", [True, False])
@pytest.mark.parametrize("case", sorted(CASES))
def test_steady_state_start_has_no_transient(case, hold_input):
    _, (b, a), _ = CASES[case]
    u0 = np.array([1.5, -0.7])
    filt = make_filter(b, a, FS, size=2, hold_input=hold_input)
    y0 = []
    t, y = simulate(filt, ConstantVectorSource(u0), n_samples=30, setup=lambda f, c: y0.append(set_steady_state(f, c, u0)))
    np.testing.assert_allclose(y0[0], u0, atol=1e-12)  # DC gain 1
    np.testing.assert_allclose(y, np.repeat(u0[:, None], 30, axis=1), atol=1e-12)  # from the first sample


def test_steady_state_scalar_u0_and_own_context():
    filt = make_butterworth(40.0, FS, size=3)
    context = filt.CreateDefaultContext()
    y0 = set_steady_state(filt, context, 0.25)
    np.testing.assert_allclose(y0, [0.25] * 3, atol=1e-12)
    filt.GetInputPort("u").FixValue(context, [0.25] * 3)
    np.testing.assert_allclose(filt.GetOutputPort("y").Eval(context), [0.25] * 3, atol=1e-12)
    with pytest.raises(ValueError, match=r"u0: \[1\.0, 2\.0\] must be a scalar or 3 finite values"):
        set_steady_state(filt, context, [1.0, 2.0])


# --- input validation ------------------------------------------------------------


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: design_butterworth(120.0, 200.0), r"cutoff_hz: 120\.0 must be below the Nyquist frequency 100\.0 Hz"),
        (lambda: design_butterworth(100.0, 200.0), r"cutoff_hz: 100\.0 must be below the Nyquist frequency 100\.0 Hz"),
        (lambda: design_lowpass_first_order(0.0, 200.0), r"cutoff_hz: 0\.0 must be positive"),
        (lambda: design_lowpass_first_order(-25.0, 200.0, "rc"), r"cutoff_hz: -25\.0 must be positive"),
        (lambda: design_lowpass_first_order(float("nan"), 200.0), r"cutoff_hz: nan must be positive"),
        (lambda: design_butterworth(40.0, 0.0), r"sample_rate_hz: 0\.0 must be positive"),
        (lambda: design_butterworth(40.0, -200.0), r"sample_rate_hz: -200\.0 must be positive"),
        (lambda: design_butterworth(40.0, "fast"), r"sample_rate_hz: 'fast' must be a positive number"),
        (lambda: design_butterworth(40.0, 200.0, order=0), r"order: 0 must be a positive int"),
        (lambda: design_butterworth(40.0, 200.0, order=2.0), r"order: 2\.0 must be a positive int"),
        (lambda: design_lowpass_first_order(25.0, 200.0, "tustin"), r"method: 'tustin' must be 'bilinear' or 'rc'"),
        (lambda: make_butterworth(40.0, 200.0, size=0), r"size: 0 must be a positive int"),
        (lambda: make_butterworth(40.0, 200.0, size=2.5), r"size: 2\.5 must be a positive int"),
        (lambda: make_butterworth(40.0, 200.0, size=True), r"size: True must be a positive int"),
        (lambda: make_filter([1.0], [1.0, -0.5], 0.0), r"sample_rate_hz: 0\.0 must be positive"),
        (lambda: make_filter([1.0], [0.0, 1.0], 200.0), r"a: \[0\.0, 1\.0\] must have a\[0\] != 0"),
        (lambda: make_filter([], [1.0], 200.0), r"b: \[\] must be a non-empty 1-D finite array"),
        (lambda: make_filter([1.0], [1.0, -1.0], 200.0), r"a: .* on or outside the unit circle"),
    ],
)
def test_input_validation(call, message):
    with pytest.raises(ValueError, match=message):
        call()
