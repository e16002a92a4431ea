"""System identification on the edge (cubli_drake.analysis.sysid; paper 001 section IV,
eqs. 22-31).

The multisine (eq. 25), the FRF estimator and its variances (eqs. 26-30) on a known
discrete system, the edge model against Drake's linearization and against the closed
form of G_1, and the full
identification (eq. 31) on the simulated ETH cube with its sensor models in the loop:
every identified parameter within 5 % of the plant's, a white residual, and a wrong
model that the cost and the whiteness test reject.  The full run uses R = 2, P = 3
(the paper: R = 4, P = 7, the CLI default) to stay fast.
"""

import json
import math

import numpy as np
import pytest
import scipy.signal

from cubli_drake.analysis import sysid
from cubli_drake.analysis.linear import linearize
from cubli_drake.control.config import TrueState
from cubli_drake.model.robot import load_robot
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

SCENARIO = diagrams_dir() / "cubli_eth_edge_sysid.yaml"


# ------------------------------------------------------------------------- multisine


def test_multisine_has_the_designed_spectrum_and_is_periodic():
    ms = sysid.random_phase_multisine(0.1, 5.0, period=10.0, sample_time=0.005, amplitude=0.1, rng=3)
    N = ms.samples_per_period
    assert N == 2000 and list(ms.lines) == list(range(1, 51))
    np.testing.assert_allclose(ms.freqs_hz, np.arange(1, 51) * 0.1)
    x = ms.signal(3)
    np.testing.assert_array_equal(x[:N], x[N:2 * N])  # periodic: no leakage over periods
    np.testing.assert_array_equal(x[:N], x[2 * N:])
    X = np.fft.rfft(x[:N]) * 2 / N
    excited = np.zeros(len(X), bool)
    excited[ms.lines] = True
    np.testing.assert_allclose(np.abs(X[excited]), 0.1, rtol=1e-9)  # flat on the grid
    assert np.max(np.abs(X[~excited])) < 1e-12  # zero elsewhere, DC included
    # sin(w t + psi) has DFT phase psi - pi/2
    np.testing.assert_allclose(np.exp(1j * np.angle(X[excited])), np.exp(1j * (ms.phases - np.pi / 2)),
                               atol=1e-9)
    assert np.all((ms.phases >= 0) & (ms.phases < 2 * np.pi))
    assert ms.rms == pytest.approx(np.sqrt(np.mean(x[:N] ** 2)), rel=1e-9)


def test_multisine_realizations_have_independent_random_phases_and_a_dc_line():
    rng = np.random.default_rng(0)
    a, b = (sysid.random_phase_multisine(rng=rng, dc=2.0) for _ in range(2))
    assert not np.allclose(a.phases, b.phases)
    np.testing.assert_array_equal(a.amplitudes, b.amplitudes)
    # The phase differences look uniform: no line agrees within 0.01 rad by chance.
    d = np.angle(np.exp(1j * (a.phases - b.phases)))
    assert np.mean(np.abs(d) < 0.01) < 0.1
    x = a.signal(1)
    assert np.mean(x) == pytest.approx(2.0, abs=1e-12)  # the DC line
    with pytest.raises(sysid.SysidError, match="no excited line"):
        sysid.random_phase_multisine(f_min=150.0, f_max=160.0)


# ----------------------------------------------------------------------------- FRF


def _known_system(T=0.005):
    """A lightly damped 2 Hz second-order low-pass, ZOH-discretized."""
    wn, zeta = 2 * np.pi * 2.0, 0.2
    b, a, _ = scipy.signal.cont2discrete(([wn ** 2], [1, 2 * zeta * wn, wn ** 2]), T, method="zoh")
    return np.ravel(b), np.ravel(a)


def test_frf_estimator_recovers_a_known_discrete_system_within_its_variance():
    T, R, P = 0.005, 4, 6
    b, a = _known_system(T)
    rng = np.random.default_rng(1)
    su, sy = 0.02, 0.05  # noise on the measured input and output
    refs, us, ys = [], [], []
    for _ in range(R):
        ms = sysid.random_phase_multisine(0.1, 5.0, 10.0, T, amplitude=0.1, rng=rng)
        r = ms.signal(P + 1)  # one transient period, then P
        y = scipy.signal.lfilter(b, a, r)
        refs.append(r)
        us.append(r + su * rng.standard_normal(r.size))
        ys.append(y + sy * rng.standard_normal(r.size))
    N, lines = ms.samples_per_period, ms.lines
    frf = sysid.estimate_frf(np.array(refs), np.array(us), np.array(ys)[:, None], N, lines, P,
                             skip_periods=1, outputs=("y",), sample_time=T)
    _, G = scipy.signal.freqz(b, a, worN=2 * np.pi * frf.freqs_hz * T)
    err = np.abs(frf.G[0] - G) ** 2
    # Within the estimated (noise) variance: |e|^2 / sigma^2 is ~F(2, 2 R (P - 1)), mean ~1.
    z = err / frf.var_noise[0]
    assert 0.6 < np.mean(z) < 1.6, np.mean(z)
    assert np.mean(np.sqrt(z) < 2.5) >= 0.95
    # The noise variance has the right size: 4 (sy^2 + |G|^2 su^2) / (N R P A^2).
    analytic = 4 * (sy ** 2 + np.abs(G) ** 2 * su ** 2) / (N * R * P * 0.1 ** 2)
    assert 0.7 < np.median(frf.var_noise[0] / analytic) < 1.4
    # A linear system: the total variance (over realizations) agrees with the noise one.
    assert 0.3 < np.median(frf.var_total[0] / frf.var_noise[0]) < 3.0
    # And the estimate is good: the known FRF to a few per cent at every line.
    assert np.max(np.abs(frf.G[0] / G - 1)) < 0.05


def test_frf_estimator_aligns_each_realization_to_its_reference():
    """Noise-free: every realization's FRF is the system's, and after the alignment of
    eq. (26) every realization's input spectrum is the same real amplitude, whatever its
    random phases."""
    T, R, P = 0.005, 3, 2
    b, a = _known_system(T)
    rng = np.random.default_rng(2)
    refs, ys = [], []
    for _ in range(R):
        r = sysid.random_phase_multisine(0.1, 5.0, 10.0, T, 0.1, rng).signal(P)
        refs.append(r)
        ys.append(scipy.signal.lfilter(b, a, np.tile(r[:2000], P + 1))[2000:])  # steady state
    refs = np.array(refs)
    frf = sysid.estimate_frf(refs, refs, np.array(ys), 2000, np.arange(1, 51), P, sample_time=T)
    _, G = scipy.signal.freqz(b, a, worN=2 * np.pi * frf.freqs_hz * T)
    np.testing.assert_allclose(frf.G[0], G, rtol=1e-9)
    for r in range(R):
        np.testing.assert_allclose(frf.G_realizations[r, 0], G, rtol=1e-9)
    np.testing.assert_allclose(frf.U_R, 0.1, rtol=1e-9)
    assert np.max(frf.var_total[0]) < 1e-20 and np.max(frf.var_noise[0]) < 1e-20


# ------------------------------------------------------------------------ edge model


def test_edge_model_matches_drakes_linearization_of_the_plant():
    geo = sysid.edge_geometry(load_robot("cubli_eth"))
    lin = linearize(load_robot("cubli_eth"), "hinge", "upright", time_step=0.0)
    names = lin.state_names
    idx = [names.index("pivot_hinge_q"), names.index("pivot_hinge_w"), names.index("wheel_1_joint_w")]
    A, B = sysid.edge_state_space(geo.truth.ratios())
    np.testing.assert_allclose(A, lin.A[np.ix_(idx, idx)], rtol=1e-9, atol=1e-12)
    # The plant's input is the wheel torque K_m u.
    np.testing.assert_allclose(B, lin.B[idx, geo.wheel_index] * geo.truth.K_m, rtol=1e-9)
    assert geo.wheel_index == 0
    assert geo.truth.K_m == 25.1e-3 and geo.truth.C_w == 0.05e-3
    assert geo.r_h(geo.truth.m_l) == pytest.approx(geo.housing_r, rel=1e-12)
    assert geo.housing_r == pytest.approx(0.075 * math.sqrt(2), rel=1e-9)


def test_edge_frf_is_the_closed_form_of_g1_and_its_zoh_the_sampled_system():
    """G_1(s) = -s / (a s^3 + (a c / b + c) s^2 - d s - d c / b) (the package docs); the
    ZOH discretization against scipy's of the same continuous system."""
    a, b, c, d = sysid.edge_geometry(load_robot("cubli_eth")).truth.ratios()
    f = np.arange(1, 51) * 0.1
    s = 2j * np.pi * f
    G1 = -s / (a * s ** 3 + (a * c / b + c) * s ** 2 - d * s - d * c / b)
    np.testing.assert_allclose(sysid.edge_frf([a, b, c, d], f, 0.0, ["theta"])[0], G1, rtol=1e-10)
    A, B = sysid.edge_state_space([a, b, c, d])
    T = 0.005
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B[:, None], np.eye(3), np.zeros((3, 1))), T, "zoh")
    z = np.exp(1j * 2 * np.pi * f * T)
    G = np.stack([np.linalg.solve(zk * np.eye(3) - Ad, Bd[:, 0]) for zk in z], axis=1)
    np.testing.assert_allclose(sysid.edge_frf([a, b, c, d], f, T), G, rtol=1e-9)


def test_the_scale_is_not_identifiable_but_the_four_ratios_are():
    geo = sysid.edge_geometry(load_robot("cubli_eth"))
    t = geo.truth
    f = np.arange(1, 51) * 0.1
    G = sysid.edge_frf(t.ratios(), f, 0.005)
    # Scaling every torque term by 1.3 changes nothing ...
    scaled = sysid.EdgeParameters(1.3 * t.K_m, 1.3 * t.C_w, 1.3 * t.Theta, 1.3 * t.Theta_w, 1.3 * t.m_l)
    np.testing.assert_allclose(sysid.edge_frf(scaled.ratios(), f, 0.005), G, rtol=1e-12)
    # ... while each ratio alone moves G_1, G_2 or G_3 (G_1 alone identifies all four).
    for i in range(4):
        x = t.ratios().copy()
        x[i] *= 1.05
        d = np.abs(sysid.edge_frf(x, f, 0.005) / G - 1)
        assert np.max(d[0]) > 1e-3, sysid.RATIO_NAMES[i]
    p = sysid.EdgeParameters.from_ratios(t.ratios(), "Theta_w", t.Theta_w)
    for k, v in t.as_dict().items():
        assert p.as_dict()[k] == pytest.approx(v, rel=1e-12)


def test_whiteness_test_tells_white_from_correlated():
    rng = np.random.default_rng(4)
    white = rng.standard_normal(50) + 1j * rng.standard_normal(50)
    assert sysid.whiteness_test(white)["passed"]
    smooth = np.convolve(white, np.ones(6) / 6, mode="same")
    out = sysid.whiteness_test(smooth)
    assert not out["passed"] and out["portmanteau_p"] < 1e-3


# ---------------------------------------------------------------- the scenario file


def test_sysid_scenario_file_is_a_valid_edge_closed_loop():
    s = load_scenario(SCENARIO)
    assert (s.robot, s.plant.pivot, s.controller.kind, s.initial.equilibrium) == \
        ("cubli_eth", "hinge", "lqr", "upright")
    assert s.estimator.kind == "multi_accelerometer" and s.sensors.noise
    sysid.check_scenario(s)  # accepted
    with pytest.raises(sysid.SysidError, match="plant.pivot must be hinge"):
        sysid.run_sysid(diagrams_dir() / "cubli_eth_corner_lqr.yaml", realizations=2, periods=2)
    with pytest.raises(sysid.SysidError, match="fix"):
        sysid.run_sysid(SCENARIO, fix="C_w")
    with pytest.raises(TypeError, match="path is required"):
        sysid.make_figure(None)  # never a default path into the source tree


# --------------------------------------------------------- identification of the cube


@pytest.fixture(scope="module")
def result():
    """The ETH cube on its edge, estimator and sensor noise in the loop; R = 2, P = 3."""
    return sysid.run_sysid(SCENARIO, realizations=2, periods=3, workers=2)


def test_identification_recovers_every_parameter_within_5_percent(result):
    params = result.summary()["parameters"]
    assert set(params) == {"K_m", "C_w", "Theta", "Theta_w", "r_h", "m_l"}
    assert params["K_m"]["fixed"] and params["K_m"]["identified"] == params["K_m"]["true"]
    for name, p in params.items():
        if p["fixed"]:
            continue
        assert abs(p["identified"] / p["true"] - 1) <= 0.05, (name, p)
        # and the error is consistent with the fit's own standard deviation
        assert abs(p["identified"] - p["true"]) < 5 * p["std"] + 1e-3 * p["true"], (name, p)
    # The true values are the plant's.
    assert params["Theta"]["true"] == pytest.approx(0.0198966, rel=1e-5)
    assert params["Theta_w"]["true"] == pytest.approx(0.57e-3, rel=1e-9)
    for r in result.ratios().values():
        assert abs(r["rel_error"]) <= 0.05


def test_other_choices_of_the_scale_also_give_the_plants_values(result):
    for fix in ("Theta_w", "Theta", "m_l"):
        params = result.rescaled(fix).parameters()
        assert params[fix]["fixed"]
        for name, p in params.items():
            if not p["fixed"]:
                assert abs(p["rel_error"]) <= 0.05, (fix, name, p)


def test_fit_residual_is_white_and_the_cost_is_what_noise_explains(result):
    out = result.summary()
    for o, w in out["whiteness"].items():
        assert w["passed"], (o, w)
        assert w["fraction_inside"] >= sysid.WHITENESS_MIN_INSIDE
    assert out["residual_white"]
    # V_ML near its expectation: R = 2 weights by the noise variance of the period spread,
    # which the closed loop's noise-driven transients inflate (sysid.FrfEstimate), so
    # somewhat below 1 (0.3-1 over seeds); far above it for a wrong model (next test).
    # The true parameters explain the data as well as the fit.
    assert 0.2 < out["fit"]["normalized_cost"] < 2.0
    assert out["fit"]["true_parameter_cost"] < 1.5 * out["fit"]["cost"]


def test_a_wrong_model_has_a_clearly_larger_cost_and_a_correlated_residual(result):
    frf, fit = result.frf, result.fit
    truth = result.geometry.truth.ratios()
    # The wheel's inertia 30 % off (Theta_w / K_m held there; the other three refitted).
    wrong = sysid.fit_edge_model(frf, fit.outputs, fit.weighting, initial=fit.ratios,
                                 fixed={1: 1.3 * truth[1]})
    assert wrong.cost > 3 * fit.cost, (wrong.cost, fit.cost)
    assert not sysid.whiteness_test(wrong.sine_residual("wheel_speed"))["passed"]
    # The friction 30 % off.
    wrong_c = sysid.fit_edge_model(frf, fit.outputs, fit.weighting, initial=fit.ratios,
                                   fixed={2: 1.3 * truth[2]})
    assert wrong_c.cost > 3 * fit.cost, (wrong_c.cost, fit.cost)
    # But K_m 30 % off is no worse: the scale is not identifiable, every parameter
    # just scales with it.
    off = result.rescaled("K_m", 1.3 * result.geometry.truth.K_m)
    assert off.fit.cost == fit.cost
    for name in ("C_w", "Theta", "Theta_w", "m_l"):
        assert off.identified.as_dict()[name] == pytest.approx(1.3 * result.identified.as_dict()[name])


def test_summary_is_the_cli_json_with_the_papers_quality(result):
    out = result.summary()
    text = json.dumps(out)  # serializable as is
    assert json.loads(text)["parameters"]["C_w"]["unit"] == "N m s/rad"
    assert out["within_5_percent"] and not out["fallen"]
    assert out["excitation"]["realizations"] == 2 and out["excitation"]["periods"] == 3
    assert out["excitation"]["lines"] == 50
    assert out["scale_fixed_by"]["parameter"] == "K_m"
    # SNR of G_2 and G_3 above the paper's 15 dB at most lines
    for o in ("theta_dot", "wheel_speed"):
        assert out["snr_db"][o]["noise_median_db"] > 15.0
    # Linear regime: current well inside the 5 A limit, tilt under a degree.
    assert out["max_abs_current_A"] < 2.5
    assert out["max_tilt_deg"] < 1.0
    assert out["wall_time_s"] > 0


def test_the_excitation_is_the_designed_multisine_at_the_analysed_samples(result):
    """The logged r (the excitation law's reference output) is the multisine, DC line
    included, sample for sample from the start of the sines on; the caller's scenario
    is left as it was (run_sysid simulates a copy)."""
    for ms, run in zip(result.multisines, result.runs):
        periods = result.transient_periods + result.settings["periods"]
        np.testing.assert_allclose(run.r, ms.signal(periods), rtol=0, atol=1e-12)
        assert len(run.u) == len(run.r) == run.y.shape[1] == periods * ms.samples_per_period
        np.testing.assert_allclose(np.diff(run.times), result.settings["sample_time_s"], rtol=1e-9)
    # Each realization ran with its own random seed: different sensor noise.
    assert not np.allclose(result.runs[0].y - result.runs[0].y_true,
                           result.runs[1].y - result.runs[1].y_true)
    assert result.scenario.excitation is None and result.scenario.duration == 10.0


def test_bode_figure_like_paper_fig_8(result, tmp_path):
    path = sysid.plot_bode(result, tmp_path / "bode.png")
    assert path.exists() and path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_noise_free_identification_is_exact():
    """True state, sensors off: the ZOH model of the data is exact, so every ratio
    comes back to 0.5 % (a check of the timing and the model, not of the noise)."""
    s = load_scenario(SCENARIO)
    s.estimator, s.sensors.noise = TrueState(), False
    # 5 s periods; the DC line's spin-up (closed-loop time constant 1.9 s) settles in
    # the 8 s + one period before the analysed periods, as in the default 3 s + 10 s.
    res = sysid.run_sysid(s, realizations=2, periods=2, period_s=5.0, f_min=0.2, settle_s=8.0)
    assert res.settings["lines"] == 25
    for name, r in res.ratios().items():
        assert abs(r["rel_error"]) < 5e-3, (name, r)
