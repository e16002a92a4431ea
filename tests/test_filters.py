"""Discrete filters (cubli_drake.laws.filters): paper 000 eq. (21), frequency response
measured on the law run as a Drake system (LawSystem), timing, channels, steady-state
start, bit-identity with Drake's LinearSystem after a ZeroOrderHold, input validation."""

import math

import numpy as np
import pytest
import scipy.signal
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    LogVectorOutput,
    Sine,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from cubli_drake.laws.filters import (
    LinearFilter,
    butterworth,
    design_butterworth,
    design_lowpass_first_order,
    lowpass_first_order,
)
from cubli_drake.systems import LawSystem

FS = 200.0  # Hz, paper 000 section 3.4
T = 1.0 / FS
MINUS_3DB = 20 * math.log10(1 / math.sqrt(2))  # -3.0103 dB

# Paper 000 eq. (21), as printed.
PAPER_BWF_B = [0.207, 0.413, 0.207]
PAPER_BWF_A = [1.0, -0.369, 0.196]
PAPER_LPF_ALPHA = 0.4424  # y[k] = 0.4424 u[k] + 0.5576 y[k-1] (the printed 1/(0.4424 z + 0.5576) is unstable)


def simulate(law, source, n_samples, u0=None):
    """Run source -> LawSystem(law), log y every T; returns (times, data) with n_samples
    columns.  ``u0``: start the filter at rest on that input (``law.steady_state``)."""
    builder = DiagramBuilder()
    src = builder.AddSystem(source)
    filt = builder.AddSystem(LawSystem(law))
    builder.Connect(src.get_output_port(0), filt.GetInputPort("u"))
    logger = LogVectorOutput(filt.GetOutputPort("y"), builder, publish_period=T)
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    if u0 is not None:
        filt.GetMyMutableContextFromRoot(context).SetDiscreteState(law.steady_state(u0))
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
        LinearFilter([1.0], [0.4424, 0.5576], FS)
    # Read as intended it is a stable, unit-DC-gain low pass.
    filt = LinearFilter([PAPER_LPF_ALPHA], [1.0, PAPER_LPF_ALPHA - 1.0], FS)
    assert LawSystem(filt).GetOutputPort("y").size() == 1
    x0 = filt.steady_state(1.0)
    assert filt.output(x0, {}, 0.0)[0] == pytest.approx([1.0], abs=1e-12)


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


# --- the law in a Drake diagram: frequency response measured by simulation -------


CASES = {
    "butterworth2_40Hz": (lambda n: butterworth(40.0, FS, size=n), design_butterworth(40.0, FS), 40.0),
    "lowpass1_bilinear_25Hz": (
        lambda n: lowpass_first_order(25.0, FS, size=n),
        design_lowpass_first_order(25.0, FS),
        25.0,
    ),
    "lowpass1_rc_25Hz": (
        lambda n: lowpass_first_order(25.0, FS, size=n, method="rc"),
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
    assert filt.name == case and LawSystem(filt).get_name() == case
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
    filt = butterworth(40.0, FS, size=2)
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
    t, y = simulate(LinearFilter(b, a, FS), source, n_samples=30)
    np.testing.assert_allclose(y[0, 1:], scipy.signal.lfilter(b, a, u_of_t(t)[0])[:-1], atol=1e-12)


def test_timing_output_is_held_between_samples():
    b, a = design_butterworth(40.0, FS)
    builder = DiagramBuilder()
    source, u_of_t = sines([13.0], phases=[0.3])
    src = builder.AddSystem(source)
    filt = builder.AddSystem(LawSystem(LinearFilter(b, a, FS)))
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


@pytest.mark.parametrize("case", sorted(CASES))
def test_timing_the_law_stepped_by_hand_is_lfilter_with_no_delay(case):
    """The law alone, no Drake: after the tick that takes u[k] its output is y[k]
    (the sample delay above is the consumer's, one tick later)."""
    make, (b, a), _ = CASES[case]
    law = make(1)
    u = np.sin(2 * np.pi * 13.0 * np.arange(40) * T + 0.3)
    x, y = law.initial_state(), []
    for k, uk in enumerate(u):
        x = law.update(x, {"u": np.array([uk])}, k * T)
        y.append(law.output(x, {}, k * T)[0][0])
    np.testing.assert_allclose(y, scipy.signal.lfilter(b, a, u), atol=1e-12)


# --- channels, structure ---------------------------------------------------------


def test_channels_are_independent():
    b, a = design_butterworth(40.0, FS)
    freqs, amps, phases = [3.0, 31.0, 77.0], [1.0, 0.2, 5.0], [0.0, 1.0, -2.0]
    source, u_of_t = sines(freqs, amps, phases)
    t, y = simulate(LinearFilter(b, a, FS, size=3), source, n_samples=60)
    u = u_of_t(t)
    for i in range(3):
        np.testing.assert_allclose(y[i, 1:], scipy.signal.lfilter(b, a, u[i])[:-1], atol=1e-12)
    # Zero on one channel stays zero while the others move.
    source, _ = sines(freqs, [1.0, 0.0, 5.0], phases)
    t, y = simulate(LinearFilter(b, a, FS, size=3), source, n_samples=60)
    assert np.all(y[1] == 0.0) and np.max(np.abs(y[0])) > 0.5 and np.max(np.abs(y[2])) > 0.3


def test_structure_names_ports_and_period():
    law = butterworth(40.0, FS, size=3, name="gyro_filter")
    filt = LawSystem(law)
    assert filt.get_name() == "gyro_filter"
    assert filt.num_input_ports() == 1 and filt.num_output_ports() == 1
    assert filt.get_input_port(0).get_name() == "u" and filt.GetInputPort("u").size() == 3
    assert filt.get_output_port(0).get_name() == "y" and filt.GetOutputPort("y").size() == 3
    event = filt.GetUniquePeriodicDiscreteUpdateAttribute()
    assert law.period == event.period_sec() == T and event.offset_sec() == 0.0
    # State: the held sample of each channel, then each channel's order-2 filter state.
    assert law.A.shape == (2, 2) and law.order == 2
    assert filt.CreateDefaultContext().get_discrete_state_vector().size() == 3 * (1 + 2)
    assert law.state_names()[:4] == ["gyro_filter.held_0", "gyro_filter.held_1",
                                     "gyro_filter.held_2", "gyro_filter.x0_0"]
    assert not law.feedthrough  # y reads the held sample, not the live input
    assert lowpass_first_order(25.0, FS).name == "lowpass1_bilinear_25Hz"


# --- steady-state start ----------------------------------------------------------


@pytest.mark.parametrize("case", sorted(CASES))
def test_steady_state_start_has_no_transient(case):
    _, (b, a), _ = CASES[case]
    u0 = np.array([1.5, -0.7])
    filt = LinearFilter(b, a, FS, size=2)
    x0 = filt.steady_state(u0)
    np.testing.assert_array_equal(x0[:2], u0)  # the hold holds u0
    np.testing.assert_allclose(filt.output(x0, {}, 0.0)[0], u0, atol=1e-12)  # DC gain 1
    np.testing.assert_allclose(filt.update(x0, {"u": u0}, 0.0), x0, atol=1e-12)  # at rest
    t, y = simulate(filt, ConstantVectorSource(u0), n_samples=30, u0=u0)
    np.testing.assert_allclose(y, np.repeat(u0[:, None], 30, axis=1), atol=1e-12)  # from the first sample


def test_steady_state_scalar_u0_and_own_context():
    law = butterworth(40.0, FS, size=3)
    filt = LawSystem(law)
    context = filt.CreateDefaultContext()
    context.SetDiscreteState(law.steady_state(0.25))
    np.testing.assert_allclose(law.output(law.steady_state(0.25), {}, 0.0)[0], [0.25] * 3, atol=1e-12)
    filt.GetInputPort("u").FixValue(context, [0.25] * 3)
    np.testing.assert_allclose(filt.GetOutputPort("y").Eval(context), [0.25] * 3, atol=1e-12)
    with pytest.raises(ValueError, match=r"u0: \[1\.0, 2\.0\] must be a scalar or 3 finite values"):
        law.steady_state([1.0, 2.0])


# --- the law against Drake's LinearSystem after a ZeroOrderHold ----------------


def zoh_linear_system(builder, law):
    """What the filters were before they were a law: a ZeroOrderHold at the law's period
    before one discrete LinearSystem with block-diagonal kron(I, A) etc. (the law's own
    tf2ss realization), at the same period.  Returns (hold, lti)."""
    eye = np.eye(law.size)
    lti = builder.AddSystem(LinearSystem(np.kron(eye, law.A), np.kron(eye, law.B),
                                         np.kron(eye, law.C), np.kron(eye, law.D), law.period))
    hold = builder.AddSystem(ZeroOrderHold(law.period, law.size))
    builder.Connect(hold.get_output_port(), lti.get_input_port())
    return hold, lti


@pytest.mark.parametrize("make", [
    lambda: butterworth(40.0, FS, size=3),
    lambda: butterworth(10.0, FS, size=2, order=4),
    lambda: lowpass_first_order(25.0, FS, size=3),
    lambda: lowpass_first_order(25.0, FS, size=1, method="rc"),
    lambda: LinearFilter([1.0, 2.0, 0.5], [2.0, -0.4], FS, size=2),
], ids=["butterworth2", "butterworth4", "lowpass1_bilinear", "lowpass1_rc", "long_b"])
def test_law_is_bit_identical_to_drakes_zoh_and_linear_system(make):
    """Both read one random, piecewise-constant input (changing half-way between the
    samples, so each sample is unambiguous) from one diagram: every logged output and
    the final states are equal to the last bit, from zero and from a steady state."""
    law = make()
    n_samples = 400
    rng = np.random.default_rng(20240531)
    values = rng.normal(scale=rng.choice([1e-3, 1.0, 1e3], size=(law.size, 1)),
                        size=(law.size, n_samples + 1))
    breaks = (np.arange(n_samples + 1) + 0.5) * T
    breaks[0] = 0.0
    for u0 in (None, values[:, 0]):
        builder = DiagramBuilder()
        src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, values)))
        filt = builder.AddSystem(LawSystem(law))
        hold, lti = zoh_linear_system(builder, law)
        builder.Connect(src.get_output_port(), filt.GetInputPort("u"))
        builder.Connect(src.get_output_port(), hold.get_input_port())
        log_law = LogVectorOutput(filt.GetOutputPort("y"), builder, publish_period=T)
        log_lti = LogVectorOutput(lti.get_output_port(), builder, publish_period=T)
        diagram = builder.Build()
        sim = Simulator(diagram)
        context = sim.get_mutable_context()
        if u0 is not None:
            x0 = law.steady_state(u0)
            filt.GetMyMutableContextFromRoot(context).SetDiscreteState(x0)
            hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), x0[:law.size])
            lti.GetMyMutableContextFromRoot(context).SetDiscreteState(x0[law.size:])
        sim.AdvanceTo((n_samples - 0.5) * T)
        y_law, y_lti = log_law.FindLog(context).data(), log_lti.FindLog(context).data()
        assert y_law.shape == (law.size, n_samples)
        assert np.max(np.abs(y_law)) > 1e-3  # the input went through
        np.testing.assert_array_equal(y_law, y_lti)
        x_law = filt.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
        x_lti = lti.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
        x_hold = hold.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
        np.testing.assert_array_equal(x_law, np.concatenate([x_hold, x_lti]))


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
        (lambda: butterworth(40.0, 200.0, size=0), r"size: 0 must be a positive int"),
        (lambda: butterworth(40.0, 200.0, size=2.5), r"size: 2\.5 must be a positive int"),
        (lambda: butterworth(40.0, 200.0, size=True), r"size: True must be a positive int"),
        (lambda: LinearFilter([1.0], [1.0, -0.5], 0.0), r"sample_rate_hz: 0\.0 must be positive"),
        (lambda: LinearFilter([1.0], [0.0, 1.0], 200.0), r"a: \[0\.0, 1\.0\] must have a\[0\] != 0"),
        (lambda: LinearFilter([], [1.0], 200.0), r"b: \[\] must be a non-empty 1-D finite array"),
        (lambda: LinearFilter([1.0], [1.0, -1.0], 200.0), r"a: .* on or outside the unit circle"),
    ],
)
def test_input_validation(call, message):
    with pytest.raises(ValueError, match=message):
        call()
