"""Frequency-domain system identification on the edge (paper 001 section IV).

The procedure of Gajamohan et al. 2013, section IV, on the simulated cube:

1. The cube balances on its edge (the hinge pivot) under the nominal edge LQR
   (``cubli_drake.control.lqr``, designed from the plant's linearization).  A
   random-phase multisine ``r`` (eq. 25) is added to the controller's current command at
   the motor input, as in Fig. 7: the motor is driven by ``tau_cmd + K_m r``, so ``r`` is
   a current [A].  Logged at the controller rate (200 Hz), sample-aligned: the input
   ``u`` = the motor driver's current (what the wheel actually gets, K_m u N m), and the
   outputs ``theta`` (tilt about the edge from the estimator's attitude),
   ``theta_dot`` (the estimator's rate: the mean of the six MPU-6050 gyros, start-up
   bias removed) and ``wheel_speed`` (the motor driver's speed of the wheel on the edge
   axis, noise 0.5 rad/s).  So the noise is the sensor models' (``cubli_drake.sensors``),
   in the loop.  With the ``true_state`` estimator the true signals are logged instead
   and Gaussian noise of the same sizes (``measurement_noise_std``) is added afterwards.
2. The FRF ``G_hat = Y_R / U_R`` (eq. 26) from R realizations of P periods, with each
   realization's spectra phase-aligned to its reference, its noise variance (eqs. 27,
   28, carried to G as in eq. 30) and its total variance (eqs. 29, 30).
3. The maximum-likelihood fit (eq. 31) of the edge model (eqs. 21, 23, 24) to G_2 and
   G_3 (``theta_dot``, ``wheel_speed``).  G_1 is estimated and plotted but not fitted by
   default: the estimator's tilt is a filter of the same gyros (plus the accelerometers
   below its 2 rad/s crossover, and a sample later), so it adds no independent
   information and its errors are correlated with G_2's.
4. A whiteness test of the normalized fit residual across frequency.

The edge model and what it can identify
---------------------------------------
State x = (theta, theta_dot, theta_w_dot) (tilt, tilt rate, wheel speed relative to the
body), input the current u.  Eq. (16) on the edge (``omega_h = (theta_dot, 0, 0)``)::

    (Theta - Theta_w) theta_dd = M g theta - K_m u + C_w theta_w_dot
    Theta_w (theta_w_dd + theta_dd) = K_m u - C_w theta_w_dot

``Theta`` is the whole robot's moment about the edge (wheels rigid, the paper's Theta),
``Theta_w`` the wheel's axial moment, ``M = m l`` the robot's mass times its centre of
mass's distance from the edge (``m_h r_h + sum m_w r_w``, eq. 16's M on this edge).

Every term is a torque, so scaling (K_m, C_w, Theta, Theta_w, M) by one factor leaves G(s)
unchanged: from a current input and kinematic outputs only four combinations are
identifiable, the ratios ``(Theta - Theta_w) / K_m``, ``Theta_w / K_m``, ``C_w / K_m`` and
``M g / K_m`` (``RATIO_NAMES``).  Those four are separately identifiable: G_1 is
``-s / (a s^3 + (a c / b + c) s^2 - d s - d c / b)`` with (a, b, c, d) the ratios, whose
numerator is fixed, so its four denominator coefficients give them back.  The fifth
number is a scale no experiment of this kind can see; ``run_sysid(fix=...)`` takes it
from one known parameter: ``K_m`` (default, the motor's datasheet torque constant),
``Theta_w`` (the wheel's CAD inertia), ``Theta`` or ``m_l``.  The fixed one is reported
with ``"fixed": true`` and is not counted as identified.

``r_h`` (the housing's centre-of-mass distance from the edge) follows from ``M`` only
with the masses known (housing and wheels weighed) and the wheels' centres known (CAD),
and only its component toward the robot's centre of mass: on one edge the gravity torque
sees the centre of mass's distance from that edge, nothing else (the paper repeats the
experiment on three edges).  ``r_h = (M - sum_w m_w d_w) / m_h``, ``d_w`` the wheel centres'
distances from the edge along that direction.  ``m_l`` (M itself) is reported too.

Friction and the DC line
------------------------
``C_w / Theta_w`` puts the wheel's friction corner at 0.014 Hz, far below the paper's
0.1-5 Hz band, where friction shifts the phase by 8 deg at the lowest line and less
above; and the closed loop pushes the input back at low frequencies.  From the band
alone C_w comes out to ~10 % (one sigma) with the shipped sensors.  So ``run_sysid`` adds
a DC line to the excitation (``dc_offset``, default 2 A): the controller cancels most of
it and the wheel settles at a mean speed (~84 rad/s), where the wheel equation averaged
over whole periods is exactly ``K_m <u> = C_w <theta_w_dot>``, i.e. ``G_3(0) = K_m / C_w``.
The DC line of the wheel speed (whose sensor has no bias) then enters eq. (31) like any
excited line; the tilt's and rate's DC lines (sensor biases; G_1(0) = G_2(0) = 0) do
not.  It also keeps the wheel off zero speed, where a real wheel's Coulomb friction
would make the loop nonlinear.

Model of the sampled data: u is piecewise constant over each controller period T and the
sensors sample at the ticks, so the data follow the zero-order-hold discretization of
the model exactly; the fit uses ``G(e^{j w T})`` of ``(A_d, B_d)``.  (The shipped sysid
scenario's plant is continuous, so the ZOH is exact; noise-free, every ratio comes back
to 0.1 %.)

Usage::

    result = run_sysid("diagrams/cubli_eth_edge_sysid.yaml")     # paper's R = 4, P = 7
    result.summary()["parameters"]      # name -> {"identified": x, "true": y, ...}
    plot_bode(result, "docs/figures/cubli_eth_sysid_bode.png")   # like paper Fig. 8
"""

import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.stats

# The paper's experiment (section IV): a 0.1 Hz grid from 0.1 to 5 Hz, R = 4 realizations
# of P = 7 consecutive periods.
PAPER_F_MIN_HZ = 0.1
PAPER_F_MAX_HZ = 5.0
PAPER_REALIZATIONS = 4
PAPER_PERIODS = 7
DEFAULT_PERIOD_S = 10.0  # 1 / 0.1 Hz grid
# Per-line amplitude [A] of the flat multisine: 50 lines of 0.1 A give an rms excitation
# of 0.5 A; with the controller's share the current peaks near 2 A, 40 % of the ETH cube's
# 5 A limit, the tilt stays within about 0.7 deg (sin(theta) = theta to 3e-5) and the
# median SNR of G_2 is ~45 dB (paper: > 15 dB).
DEFAULT_AMPLITUDE_A = 0.1
AUTO_TOTAL_MIN_R = 4  # weighting "auto": the total variance from this many realizations on
# s from the release (controller start, DC line on) to the sines: with the transient
# period, 13 s = 7 time constants of the loop's slowest pole (0.53 rad/s) for the wheel's
# spin-up to its DC speed.
DEFAULT_SETTLE_S = 3.0
# A DC line in the excitation [A]: the controller cancels most of it and the wheel settles
# at a mean speed of about -42 rad/s per A (the LQR's wheel-speed gain against it), so
# that friction, a DC effect whose corner C_w / Theta_w (0.014 Hz) lies far below the
# band, is measured on the DC line: K_m <u> = C_w <theta_w_dot>.  2 A: ~84 rad/s
# (800 rpm); the wheel then never crosses zero speed either.
DEFAULT_DC_OFFSET_A = 2.0
WHITENESS_MIN_INSIDE = 0.8  # whiteness_test: the fraction of lags inside the 95 % band
OUTPUTS = ("theta", "theta_dot", "wheel_speed")  # G_1, G_2, G_3 of eq. (24)
OUTPUT_UNITS = {"theta": "rad/A", "theta_dot": "rad/s/A", "wheel_speed": "rad/s/A"}
DEFAULT_FIT_OUTPUTS = ("theta_dot", "wheel_speed")
RATIO_NAMES = ("Theta_hat/K_m", "Theta_w/K_m", "C_w/K_m", "M_g/K_m")
PARAMETER_NAMES = ("K_m", "C_w", "Theta", "Theta_w", "r_h", "m_l")
PARAMETER_UNITS = {"K_m": "N m/A", "C_w": "N m s/rad", "Theta": "kg m^2",
                   "Theta_w": "kg m^2", "r_h": "m", "m_l": "kg m"}
SCALE_CHOICES = ("K_m", "Theta_w", "Theta", "m_l")


class SysidError(ValueError):
    """A sysid option or scenario is unusable; the message says which and why."""


# =============================================================================== multisine


@dataclass
class Multisine:
    """One realization of the random-phase multisine of eq. (25), sampled.

    ``r[k] = sum_l A_l sin(2 pi l k / N + psi_l)``, k = 0..N-1 one period, for the DFT
    lines ``lines`` (frequency ``l / (N T)``).  Periodic in N samples exactly, so a DFT
    over whole periods has no leakage.
    """

    sample_time: float  # T [s]
    samples_per_period: int  # N
    lines: np.ndarray  # excited DFT lines (ints)
    amplitudes: np.ndarray  # A_l
    phases: np.ndarray  # psi_l in [0, 2 pi)
    dc: float = 0.0  # A_0: a constant added to the sum (run_sysid's dc_offset)

    @property
    def period(self) -> float:
        return self.samples_per_period * self.sample_time

    @property
    def freqs_hz(self) -> np.ndarray:
        return self.lines / self.period

    def signal(self, periods: int = 1) -> np.ndarray:
        N = self.samples_per_period
        k = np.arange(N * int(periods)) % N  # exactly periodic, also in floating point
        arg = 2 * np.pi * np.outer(k, self.lines) / N + self.phases
        return np.sin(arg) @ self.amplitudes + self.dc

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.sum(self.amplitudes ** 2) / 2))


def random_phase_multisine(
    f_min: float = PAPER_F_MIN_HZ,
    f_max: float = PAPER_F_MAX_HZ,
    period: float = DEFAULT_PERIOD_S,
    sample_time: float = 0.005,
    amplitude: float = DEFAULT_AMPLITUDE_A,
    rng: "np.random.Generator | int | None" = None,
    dc: float = 0.0,
) -> Multisine:
    """A flat random-phase multisine: every line of the 1/period grid in [f_min, f_max]
    with amplitude ``amplitude``, phases uniform in [0, 2 pi) from ``rng``; plus ``dc``."""
    if not (period > 0 and sample_time > 0):
        raise SysidError(f"period {period!r} and sample_time {sample_time!r} must be > 0")
    N = int(round(period / sample_time))
    if abs(N * sample_time - period) > 1e-9 * period:
        raise SysidError(f"period {period} s is not a whole number of samples of {sample_time} s")
    lo = int(math.ceil(f_min * period - 1e-9))
    hi = int(math.floor(f_max * period + 1e-9))
    lo = max(lo, 1)
    if hi < lo or hi >= N / 2:
        raise SysidError(f"no excited line: f_min {f_min} Hz, f_max {f_max} Hz, grid {1 / period} Hz, "
                         f"Nyquist {0.5 / sample_time} Hz")
    if not amplitude > 0:
        raise SysidError(f"amplitude {amplitude!r} must be > 0")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lines = np.arange(lo, hi + 1)
    return Multisine(sample_time, N, lines, np.full(len(lines), float(amplitude)),
                     rng.uniform(0.0, 2 * np.pi, len(lines)), float(dc))


# ===================================================================================== FRF


def period_spectra(x: np.ndarray, N: int, periods: int, lines: np.ndarray,
                   skip_periods: int = 0) -> np.ndarray:
    """DFT of each period of ``x`` (..., samples) at ``lines``: (..., periods, K)."""
    x = np.asarray(x, float)
    start = skip_periods * N
    need = start + periods * N
    if x.shape[-1] < need:
        raise SysidError(f"{x.shape[-1]} samples, need {need} ({skip_periods} + {periods} periods of {N})")
    seg = x[..., start:need].reshape(x.shape[:-1] + (periods, N))
    return np.fft.rfft(seg, axis=-1)[..., lines] * (2.0 / N)  # amplitude-scaled


@dataclass
class FrfEstimate:
    """The nonparametric FRF of eqs. (26)-(30) at the excited lines.

    ``G`` (n_out, K) = Y_R / U_R; ``var_total`` = sigma_G^2 of eq. (30) (noise and
    nonlinear distortions, from the spread over realizations); ``var_noise`` = the same
    expression with the noise (co)variances of eqs. (27)-(28) (the spread over periods).
    ``U_R``, ``Y_R``: the averaged, reference-phase-aligned spectra; ``var_*_e`` the
    variances of e = Y_R - G U_R (what eq. 31 divides by: sigma_G^2 |U_R|^2).

    In a closed loop driven by sensor noise, each period's DFT of the noise-driven motion
    carries a transient term (its state at the period's end differs from the start) that
    telescopes in the P-period mean; the spread over periods then overstates the variance
    of the mean (most at low frequencies), and ``var_total`` can lie below
    ``var_noise``, unlike paper Fig. 8 where nonlinearities put it 5 dB above.
    """

    freqs_hz: np.ndarray
    outputs: Tuple[str, ...]
    sample_time: float
    G: np.ndarray
    U_R: np.ndarray
    Y_R: np.ndarray
    var_total: Optional[np.ndarray]  # None when R < 2
    var_noise: Optional[np.ndarray]  # None when P < 2
    realizations: int
    periods: int
    G_realizations: np.ndarray = field(default=None)  # (R, n_out, K): Y^[r] / U^[r]

    def index(self, output: str) -> int:
        return self.outputs.index(output)

    def variance(self, kind: str = "total") -> np.ndarray:
        v = self.var_total if kind == "total" else self.var_noise
        if v is None:
            raise SysidError(f"the {kind} variance needs {'R' if kind == 'total' else 'P'} >= 2")
        return v

    def snr_db(self, kind: str = "noise") -> np.ndarray:
        """20 log10 |G| / sigma_G per output and line."""
        return 20 * np.log10(np.abs(self.G) / np.sqrt(self.variance(kind)))


def _covariances(X: np.ndarray, Z: np.ndarray, axis: int) -> np.ndarray:
    """Sample covariance of the mean along ``axis``: 1/(n(n-1)) sum (X - Xm)(Z - Zm)^*."""
    n = X.shape[axis]
    dX = X - X.mean(axis=axis, keepdims=True)
    dZ = Z - Z.mean(axis=axis, keepdims=True)
    return np.sum(dX * np.conj(dZ), axis=axis) / (n * (n - 1))


def _frf_variance(G, U, s_yy, s_uu, s_yu):
    """Eq. (30): (s_YY + G s_UU G^* - s_YU G^* - G s_UY) / |U|^2, real."""
    v = s_yy.real + (np.abs(G) ** 2) * s_uu.real - 2 * np.real(s_yu * np.conj(G))
    return np.maximum(v, 0.0) / np.abs(U) ** 2


def estimate_frf(r: np.ndarray, u: np.ndarray, y: np.ndarray, samples_per_period: int,
                 lines: np.ndarray, periods: int, skip_periods: int = 0,
                 outputs: Sequence[str] = OUTPUTS, sample_time: float = 1.0) -> FrfEstimate:
    """Eqs. (26)-(30) from R realizations.

    r, u: (R, samples); y: (R, n_out, samples), each realization with ``skip_periods``
    transient periods followed by ``periods`` steady-state periods of
    ``samples_per_period`` samples.  Each realization's spectra are multiplied by
    ``e^{-j angle R(w)}`` of its reference (the phase alignment under eq. 26) before
    the realizations are averaged.
    """
    r, u, y = np.atleast_2d(r), np.atleast_2d(u), np.asarray(y, float)
    if y.ndim == 2:
        y = y[:, None, :]
    R = r.shape[0]
    if not (u.shape[0] == R and y.shape[0] == R):
        raise SysidError(f"r, u, y disagree on the number of realizations: {r.shape}, {u.shape}, {y.shape}")
    lines = np.asarray(lines)
    N, P = samples_per_period, periods
    Rs = period_spectra(r, N, P, lines, skip_periods).mean(axis=1)  # (R, K)
    align = np.exp(-1j * np.angle(Rs))  # (R, K)
    Up = period_spectra(u, N, P, lines, skip_periods) * align[:, None, :]  # (R, P, K)
    Yp = period_spectra(y, N, P, lines, skip_periods) * align[:, None, None, :]  # (R, n, P, K)
    Ur = Up.mean(axis=1)  # U^[r]: (R, K)
    Yr = Yp.mean(axis=2)  # Y^[r]: (R, n, K)
    U_R = Ur.mean(axis=0)
    Y_R = Yr.mean(axis=0)
    G = Y_R / U_R
    var_noise = var_total = None
    if P >= 2:  # eqs. (27)-(28): per realization over periods, then / R^2
        s_uu = _covariances(Up, Up, axis=1).sum(axis=0) / R ** 2
        s_yy = _covariances(Yp, Yp, axis=2).sum(axis=0) / R ** 2
        s_yu = _covariances(Yp, Up[:, None], axis=2).sum(axis=0) / R ** 2
        var_noise = _frf_variance(G, U_R, s_yy, s_uu, s_yu)
    if R >= 2:  # eq. (29) over realizations, eq. (30)
        s_uu = _covariances(Ur, Ur, axis=0)
        s_yy = _covariances(Yr, Yr, axis=0)
        s_yu = _covariances(Yr, Ur[:, None], axis=0)
        var_total = _frf_variance(G, U_R, s_yy, s_uu, s_yu)
    return FrfEstimate(freqs_hz=lines / (N * sample_time), outputs=tuple(outputs),
                       sample_time=sample_time, G=G, U_R=U_R, Y_R=Y_R, var_total=var_total,
                       var_noise=var_noise, realizations=R, periods=P,
                       G_realizations=Yr / Ur[:, None, :])


# ============================================================================ edge model


def edge_state_space(ratios: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of eq. (23), state (theta, theta_dot, theta_w_dot), input current,
    from the identifiable ratios (a, b, c, d) = (Theta_hat, Theta_w, C_w, M g) / K_m."""
    a, b, c, d = (float(v) for v in ratios)
    A = np.array([[0.0, 1.0, 0.0],
                  [d / a, 0.0, c / a],
                  [-d / a, 0.0, -c / a - c / b]])
    B = np.array([0.0, -1.0 / a, 1.0 / a + 1.0 / b])
    return A, B


def _zoh(A: np.ndarray, B: np.ndarray, T: float):
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n]


def edge_frf(ratios: Sequence[float], freqs_hz: np.ndarray, sample_time: float = 0.0,
             outputs: Sequence[str] = OUTPUTS) -> np.ndarray:
    """G(w) of eq. (24) for ``outputs`` (n_out, K): continuous if ``sample_time`` is 0,
    else the zero-order-hold discretization at ``sample_time`` evaluated on e^{j w T}."""
    A, B = edge_state_space(ratios)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    rows = [OUTPUTS.index(o) for o in outputs]
    if sample_time > 0:
        A, B = _zoh(A, B, sample_time)
        z = np.exp(1j * w * sample_time)
    else:
        z = 1j * w
    eye = np.eye(A.shape[0])
    X = np.stack([np.linalg.solve(zk * eye - A, B) for zk in z], axis=1)  # (3, K)
    return X[rows]


@dataclass
class EdgeParameters:
    """The edge model's physical parameters (SI) and the identifiable ratios they give."""

    K_m: float
    C_w: float
    Theta: float
    Theta_w: float
    m_l: float  # M: mass times the centre of mass's distance from the edge [kg m]
    gravity: float = 9.81

    def ratios(self) -> np.ndarray:
        return np.array([self.Theta - self.Theta_w, self.Theta_w, self.C_w,
                         self.m_l * self.gravity]) / self.K_m

    @staticmethod
    def from_ratios(ratios: Sequence[float], fix: str, value: float, gravity: float = 9.81) -> "EdgeParameters":
        """The parameters with the unobservable scale taken from ``fix`` = ``value``."""
        a, b, c, d = (float(v) for v in ratios)
        if fix == "K_m":
            K = value
        elif fix == "Theta_w":
            K = value / b
        elif fix == "Theta":
            K = value / (a + b)
        elif fix == "m_l":
            K = value * gravity / d
        else:
            raise SysidError(f"fix: {fix!r} is not one of {', '.join(SCALE_CHOICES)}")
        return EdgeParameters(K_m=K, C_w=c * K, Theta=(a + b) * K, Theta_w=b * K,
                              m_l=d * K / gravity, gravity=gravity)

    def as_dict(self) -> Dict[str, float]:
        return {"K_m": self.K_m, "C_w": self.C_w, "Theta": self.Theta,
                "Theta_w": self.Theta_w, "m_l": self.m_l}


@dataclass
class EdgeGeometry:
    """What r_h needs beside M, and the plant's true values (cubli_drake.plant)."""

    edge_axis_B: np.ndarray  # unit, body frame
    wheel_index: int  # the wheel whose axis is the edge's
    housing_mass: float
    housing_r: float  # true housing CoM distance from the edge [m]
    wheel_masses: np.ndarray
    wheel_d: np.ndarray  # wheel centres' distances from the edge toward the CoM [m]
    truth: EdgeParameters

    def r_h(self, m_l: float) -> float:
        return float((m_l - self.wheel_masses @ self.wheel_d) / self.housing_mass)


def edge_geometry(robot="cubli_eth", gravity: Optional[float] = None) -> EdgeGeometry:
    """True edge parameters from the plant: Theta and Theta_w from ``mass_properties``
    (Drake's inertia about the pivot corner O and the wheels' axial moments), M = m l from
    its total mass and centre of mass, r_h from the housing body's own mass and centre of
    mass; K_m and C_w from the robot spec (motor.torque_constant, wheel_friction.viscous).
    """
    from .plant import GRAVITY, PlantConfig, build_cube_diagram, mass_properties
    from .robots import load_robot

    spec = load_robot(robot)
    g = GRAVITY if gravity is None else gravity
    mp = mass_properties(spec)
    e = np.array([1.0, 0.0, 0.0])  # the hinge edge: body x through O (cubli_drake.plant)
    wheel = int(np.argmax(np.abs(mp.wheel_axes_B @ e)))
    if abs(mp.wheel_axes_B[wheel] @ e) < 0.999:
        raise SysidError(f"robot {spec.name!r}: no wheel spins about the edge (body x)")

    def perp(p):
        p = np.asarray(p, float)
        return p - (p @ e) * e

    com_perp = perp(mp.p_BoBcm)
    l = float(np.linalg.norm(com_perp))
    n = com_perp / l
    _, cube = build_cube_diagram(spec, PlantConfig(pivot="hinge", time_step=0.0))
    plant, body = cube.plant, cube.body
    ctx = plant.CreateDefaultContext()  # wheel angles 0: wheel frames as in the URDF
    m_h = body.default_mass()
    p_h = body.default_com()
    masses, d = [], []
    for joint in cube.wheel_joints:
        w = joint.child_body()
        X_BW = plant.CalcRelativeTransform(ctx, body.body_frame(), w.body_frame())
        masses.append(w.default_mass())
        d.append(float(perp(X_BW.multiply(w.default_com())) @ n))
    truth = EdgeParameters(
        K_m=float(spec.motor.torque_constant), C_w=float(spec.wheel_friction.viscous),
        Theta=float(e @ mp.I_O @ e), Theta_w=float(mp.wheel_axial[wheel]),
        m_l=float(mp.mass * l), gravity=g)
    return EdgeGeometry(edge_axis_B=e, wheel_index=wheel, housing_mass=float(m_h),
                        housing_r=float(np.linalg.norm(perp(p_h))), wheel_masses=np.array(masses),
                        wheel_d=np.array(d), truth=truth)


# ===================================================================================== fit

# Outputs whose DC line (when the excitation has a DC offset) enters the fit.  The wheel
# speed's sensor has no bias, and G_3(0) = K_m / C_w: in periodic steady state the wheel
# equation averaged over whole periods is K_m <u> = C_w <theta_w_dot> exactly.  The
# tilt's and the rate's DC carry the sensors' residual biases (and G_1(0) = G_2(0) = 0).
DC_OUTPUTS = ("wheel_speed",)


@dataclass
class EdgeFit:
    """The ML estimate of the identifiable ratios (eq. 31)."""

    ratios: np.ndarray
    ratio_std: np.ndarray  # from the Gauss-Newton covariance, scaled by the cost
    cost: float  # V_ML
    dof: int  # real degrees of freedom: 2 x (complex residuals used) - free ratios
    residual: np.ndarray  # (n_out, K): (G_hat - G(eta)) / sigma_G, complex; 0 where unused
    used: np.ndarray  # (n_out, K) bool: which (output, line) pairs enter the cost
    model: np.ndarray  # (n_out, K) G(eta) at the lines
    outputs: Tuple[str, ...]
    weighting: str
    free: Tuple[bool, ...]
    dc: np.ndarray  # (K,) bool: the DC line (left out of the whiteness test)
    starts: int = 0
    success: bool = True

    @property
    def normalized_cost(self) -> float:
        """V_ML over its expectation dof / 2 (each complex residual |e|^2 / sigma^2 has
        mean 1): about 1 for a right model and right variances (somewhat above 1 with
        variances estimated from few periods or realizations)."""
        return 2 * self.cost / max(self.dof, 1)

    def sine_residual(self, output: str) -> np.ndarray:
        """The residual of ``output`` on the multisine's lines (DC left out)."""
        i = self.outputs.index(output)
        keep = self.used[i] & ~self.dc
        return self.residual[i, keep]


def _fit_mask(frf: FrfEstimate, outputs) -> np.ndarray:
    dc = frf.freqs_hz == 0
    return np.array([~dc | (o in DC_OUTPUTS) for o in outputs])


def _weights(frf: FrfEstimate, outputs, weighting: str) -> np.ndarray:
    """1 / sigma_G on the used (output, line) pairs, 0 elsewhere."""
    rows = [frf.index(o) for o in outputs]
    var = frf.variance(weighting)[rows]
    use = _fit_mask(frf, outputs)
    floor = 1e-12 * np.max(var[use])  # a variance that came out 0 must not divide
    return np.where(use, 1.0 / np.sqrt(np.maximum(var, floor)), 0.0)


def ml_cost(frf: FrfEstimate, ratios: Sequence[float], outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
            weighting: str = "total") -> float:
    """V_ML of eq. (31): sum over lines and outputs of |Y_R - G(eta) U_R|^2 / (sigma_G^2 |U_R|^2)."""
    rows = [frf.index(o) for o in outputs]
    Gm = edge_frf(ratios, frf.freqs_hz, frf.sample_time, outputs)
    e = (frf.G[rows] - Gm) * _weights(frf, outputs, weighting)
    return float(np.sum(np.abs(e) ** 2))


def fit_edge_model(frf: FrfEstimate, outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
                   weighting: str = "total", initial: Optional[Sequence[float]] = None,
                   fixed: Optional[Dict[int, float]] = None, spread: float = 2.0) -> EdgeFit:
    """Minimize eq. (31) over the identifiable ratios (log-parametrized, so positive).

    The sum runs over the excited lines of ``outputs`` (and the DC line of the wheel speed
    when the FRF has one, ``DC_OUTPUTS``), each weighted by 1 / sigma_G^2 of
    ``weighting`` (``total``: eq. 30; ``noise``: eqs. 27-28).  The search runs from
    ``initial`` (the four ratios ``RATIO_NAMES``) and from every corner of
    ``initial x spread^{+-1}``, and keeps the lowest cost.  ``fixed``: ratio index ->
    value held constant (a deliberately wrong model).
    """
    if weighting not in ("total", "noise"):
        raise SysidError(f"weighting: {weighting!r} is not 'total' or 'noise'")
    for o in outputs:
        if o not in frf.outputs:
            raise SysidError(f"output {o!r} is not in the FRF's {frf.outputs}")
    outputs = tuple(outputs)
    fixed = dict(fixed or {})
    x0 = np.log(np.asarray(initial if initial is not None else np.ones(4), float))
    free = [i for i in range(4) if i not in fixed]
    rows = [frf.index(o) for o in outputs]
    Gd = frf.G[rows]
    W = _weights(frf, outputs, weighting)
    use = W > 0

    def full(z):
        x = x0.copy()
        x[free] = z
        for i, v in fixed.items():
            x[i] = math.log(v)
        return np.exp(x)

    def resid(z):
        e = ((Gd - edge_frf(full(z), frf.freqs_hz, frf.sample_time, outputs)) * W)[use]
        return np.concatenate([e.real, e.imag])

    starts = [x0[free]]
    if spread > 1 and free:
        for corner in np.ndindex(*(2,) * len(free)):
            starts.append(x0[free] + math.log(spread) * (2 * np.array(corner) - 1))
    best = None
    if not free:
        z = np.zeros(0)
        r = resid(z)
        best = scipy.optimize.OptimizeResult(x=z, cost=0.5 * float(r @ r), jac=np.zeros((r.size, 0)),
                                             success=True)
    for z0 in starts if free else []:
        try:
            sol = scipy.optimize.least_squares(resid, z0, method="lm", xtol=1e-12, ftol=1e-12,
                                               max_nfev=2000)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        raise SysidError("the fit failed from every start")
    ratios = full(best.x)
    cost = float(2 * best.cost)
    dof = 2 * int(use.sum()) - len(free)
    std = np.zeros(4)
    if free:
        J = best.jac
        try:
            cov = np.linalg.inv(J.T @ J) * max(cost / max(dof, 1), 1e-300)
            std[free] = ratios[free] * np.sqrt(np.diag(cov))  # d ratio = ratio d log(ratio)
        except np.linalg.LinAlgError:
            std[free] = np.nan
    model = edge_frf(ratios, frf.freqs_hz, frf.sample_time, outputs)
    return EdgeFit(ratios=ratios, ratio_std=std, cost=cost, dof=dof, residual=(Gd - model) * W,
                   used=use, model=model, outputs=outputs, weighting=weighting,
                   free=tuple(i in free for i in range(4)), dc=frf.freqs_hz == 0,
                   starts=len(starts), success=bool(best.success))


# ============================================================================== whiteness


def whiteness_test(residual: np.ndarray, max_lag: Optional[int] = None, level: float = 0.95) -> dict:
    """Normalized autocorrelation of a residual across frequency (lags 1..max_lag).

    ``rho(m) = sum_k e_k e_{k+m}^* / sum_k |e_k|^2`` of the complex residual.
    For a white circular residual K |rho(m)|^2 is about Exp(1), so ``|rho(m)|`` lies
    within ``sqrt(-ln(1 - level) / K)`` with probability ``level``; the test passes when
    at least ``WHITENESS_MIN_INSIDE`` (80 %) of the lags do (for 12 lags a white residual
    fails that with probability 2 %).  Also the portmanteau (Ljung-Box) statistic
    ``Q = 2 K sum |rho(m)|^2`` ~ chi^2(2 max_lag) and its p-value.
    """
    e = np.asarray(residual, complex).ravel()
    K = e.size
    max_lag = max_lag or max(1, min(15, K // 4))
    # Not mean-removed: a right model's residual has zero mean, and a wrong model's
    # systematic error is often nearly constant across the lines (an error in |G| at
    # constant SNR), which a mean removal would hide.
    denom = float(np.sum(np.abs(e) ** 2))
    rho = np.array([np.sum(e[:-m] * np.conj(e[m:])) / denom for m in range(1, max_lag + 1)])
    bound = math.sqrt(-math.log(1 - level) / K)
    inside = np.abs(rho) <= bound
    Q = 2 * K * float(np.sum(np.abs(rho) ** 2))
    p = float(scipy.stats.chi2.sf(Q, 2 * max_lag))
    return {
        "lags": list(range(1, max_lag + 1)),
        "abs_rho": [float(v) for v in np.abs(rho)],
        "bound": bound,
        "fraction_inside": float(np.mean(inside)),
        "portmanteau_Q": Q,
        "portmanteau_p": p,
        "passed": bool(np.mean(inside) >= WHITENESS_MIN_INSIDE),
    }


# ============================================================================== simulation


@dataclass
class SysidRun:
    """One realization's logs at the controller rate, aligned sample by sample."""

    r: np.ndarray  # excitation [A]
    u: np.ndarray  # motor current [A]
    y: np.ndarray  # (3, n): OUTPUTS (measured)
    y_true: np.ndarray  # (3, n): the same from the plant's state
    times: np.ndarray
    fallen: bool
    max_abs_current: float
    max_tilt: float  # rad, over the analysed periods
    simulated_s: float = 0.0  # the whole run, start-up included


class _Excitation:
    """Factory for the held multisine source (built lazily: pydrake imports)."""

    @staticmethod
    def make(multisine: Multisine, start: float, dc_start: float, num_wheels: int, wheel: int,
             gain: float):
        from pydrake.systems.framework import LeafSystem

        period = multisine.sample_time
        sines = multisine.signal(1) - multisine.dc

        class MultisineSource(LeafSystem):
            """``gain * r[k]`` on one wheel's command, held over controller periods: the
            DC part from ``dc_start``, the sines from ``start`` (r[0] there, repeating);
            zero before.  Output ``reference``: r itself [A]."""

            def __init__(self):
                super().__init__()
                self._k0 = int(round(start / period))
                self._k_dc = int(round(dc_start / period))
                self._x = self.DeclareDiscreteState(num_wheels)
                self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
                self.DeclareVectorOutputPort(
                    "command", num_wheels,
                    lambda c, o: o.SetFromVector(c.get_discrete_state(self._x).value()),
                    prerequisites_of_calc={self.xd_ticket()})
                self.DeclareVectorOutputPort(
                    "reference", 1,
                    lambda c, o: o.SetFromVector([c.get_discrete_state(self._x).value()[wheel] / gain]),
                    prerequisites_of_calc={self.xd_ticket()})

            def _update(self, context, discrete_state):
                k = int(round(context.get_time() / period))
                v = np.zeros(num_wheels)
                if k >= self._k_dc:
                    v[wheel] += gain * multisine.dc
                if k >= self._k0:
                    v[wheel] += gain * sines[(k - self._k0) % len(sines)]
                discrete_state.set_value(self._x, v)

        return MultisineSource()


def measurement_noise_std(robot="cubli_eth", rate: Optional[float] = None) -> Dict[str, float]:
    """Per-sample noise of the measured outputs with the shipped sensor models: the mean of
    the IMUs' MPU-6050 gyros (white noise density / sqrt(T), quantization LSB / sqrt(12),
    averaged over the IMUs), the driver's wheel speed (spec encoder.speed_noise) and the
    tilt (the gyro's, integrated over a sample: small).  Used with ``estimator:
    true_state`` and ``sensors.noise``, added to the true logged outputs."""
    from .robots import load_robot
    from .sensors import mpu6050_gyro

    spec = load_robot(robot)
    n_imu = max(1, len(spec.imus))
    g = mpu6050_gyro()
    rate = rate or (spec.imus[0].rate if spec.imus else 200.0)
    gyro = math.sqrt((g.noise_density * math.sqrt(rate)) ** 2 + g.lsb ** 2 / 12) / math.sqrt(n_imu)
    return {"theta": math.radians(0.05), "theta_dot": gyro, "wheel_speed": float(spec.encoder.speed_noise)}


def _build(scenario, excitation, wheel: int, log_period: float):
    """The scenario's closed loop (plant, sensors, estimator, LQR, motor) plus the
    excitation on the motor command, and loggers.  Mirrors cubli_drake.diagram for the
    hinge + LQR case, with an adder between controller and motor."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, LogVectorOutput

    from .control.lqr import LqrController, design_lqr
    from .control.motor import make_motor
    from .diagram import STATE_PORTS, HoldPose, add_state_sources, coarse_wheel_speed
    from .plant import add_cube_plant
    from .robots import load_robot

    s = scenario
    spec = load_robot(s.robot)
    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, s.plant)
    plant = cube.plant
    c = s.controller
    design = design_lqr(spec, "hinge", "upright", period=0.0 if c.lqr_continuous else c.period,
                        weights=c.lqr_weights, integrator=c.lqr_integrator)
    ctrl = b.AddSystem(LqrController(design, c.period, c.torque_limit or None,
                                     math.radians(c.fall_limit_deg), start=c.start))
    ctrl.set_name("controller_lqr")
    if s.estimator != "true_state" and coarse_wheel_speed(spec):
        raise SysidError(f"robot {spec.name!r}: Hall-only wheel speeds need the wheel speed "
                         "observer; sysid supports the driver's speed (encoder.velocity: driver)")
    sources, _, _, _ = add_state_sources(b, cube, s)
    for p in STATE_PORTS:
        b.Connect(sources[p], ctrl.GetInputPort(p))
    src = b.AddSystem(excitation)
    src.set_name("multisine")
    add = b.AddSystem(Adder(2, spec.num_wheels))
    add.set_name("command_plus_excitation")
    b.Connect(ctrl.GetOutputPort("torque"), add.get_input_port(0))
    b.Connect(src.GetOutputPort("command"), add.get_input_port(1))
    motor = make_motor(b, cube)
    if motor.current is None:
        raise SysidError(f"robot {spec.name!r}: the motor model has no current output (K_t unknown)")
    b.Connect(add.get_output_port(), motor.command)
    if s.initial.hold_until > 0:
        hold = b.AddSystem(HoldPose(cube, s.initial.hold_until))
        hold.set_name("hand_hold")
        b.Connect(plant.get_state_output_port(), hold.get_input_port())
        b.Connect(hold.get_output_port(), plant.get_applied_generalized_force_input_port())
    logs = {
        "r": LogVectorOutput(src.GetOutputPort("reference"), b, log_period),
        "current": LogVectorOutput(motor.current, b, log_period),
        "quaternion": LogVectorOutput(sources["quaternion"], b, log_period),
        "angular_velocity": LogVectorOutput(sources["angular_velocity"], b, log_period),
        "wheel_speed": LogVectorOutput(sources["wheel_speed"], b, log_period),
        "state": LogVectorOutput(plant.get_state_output_port(), b, log_period),
        "fallen": LogVectorOutput(ctrl.GetOutputPort("fallen"), b, log_period),
    }
    diagram = b.Build()
    return diagram, cube, logs


def _check_scenario(s) -> None:
    where = s.source or s.name or "scenario"
    if s.plant.pivot != "hinge" or s.initial.equilibrium not in ("upright", "edge"):
        raise SysidError(f"{where}: sysid balances on the edge: plant.pivot must be hinge and "
                         f"initial.equilibrium upright (got {s.plant.pivot!r}, {s.initial.equilibrium!r})")
    if s.controller.type != "lqr":
        raise SysidError(f"{where}: sysid needs the nominal edge controller: controller.type lqr "
                         f"(got {s.controller.type!r})")
    if not s.motor:
        raise SysidError(f"{where}: sysid needs the motor model (motor: true): u is its current")
    if s.jump.enabled or s.disturbances:
        raise SysidError(f"{where}: sysid runs the plain closed loop: no jump, no disturbances")


def simulate_realization(scenario, multisine: Multisine, periods: int, seed: int = 0,
                         settle: float = DEFAULT_SETTLE_S, skip_periods: int = 0) -> SysidRun:
    """Simulate the closed loop with ``periods`` periods of ``multisine`` after start-up.

    The multisine's sines start ``settle`` seconds after the controller (scenario
    ``controller.start``) and the hand's release (``initial.hold_until``), rounded to a
    controller tick, its DC part already at the release; the returned logs start with
    the sines.  ``skip_periods``: how many of them are transient (left out of the
    reported maximum tilt).
    """
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from .plant import set_equilibrium
    from .robots import load_robot

    s = scenario
    T = s.controller.period
    if abs(multisine.sample_time - T) > 1e-12:
        raise SysidError(f"multisine sample time {multisine.sample_time} != controller period {T}")
    geo = edge_geometry(s.robot, s.plant.gravity)
    spec = load_robot(s.robot)
    K_nom = float(spec.motor.torque_constant)
    t_on = math.ceil(max(s.controller.start, s.initial.hold_until) / T - 1e-9) * T
    t0 = math.ceil((t_on + settle) / T - 1e-9) * T
    src = _Excitation.make(multisine, t0, t_on, spec.num_wheels, geo.wheel_index, K_nom)
    diagram, cube, logs = _build(s, src, geo.wheel_index, T)
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    diagram.SetRandomContext(ctx, RandomGenerator(int(seed)))
    pc = cube.plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "upright")
    cube.pivot_joint.set_angle(pc, cube.pivot_joint.get_angle(pc) + math.radians(s.initial.tilt_deg))
    cube.pivot_joint.set_angular_rate(pc, float(s.initial.angular_velocity[0]))
    for joint, speed in zip(cube.wheel_joints, s.initial.wheel_speed):
        joint.set_angular_rate(pc, float(speed))
    n = periods * multisine.samples_per_period
    t_end = t0 + (n + 1) * T
    simulator.AdvanceTo(t_end)
    data = {k: v.FindLog(ctx) for k, v in logs.items()}
    times = data["r"].sample_times()
    # The loggers publish before the tick's updates: the sample at (k + 1) T holds the
    # command applied over [k T, (k + 1) T) and the sensors' samples taken at k T.
    # Sampled sensors (IMUs, encoders) and the estimator hold their tick-k T samples at
    # (k + 1) T too; signals computed from the plant's state (the true state) are the
    # state at the logging instant, so they are taken one sample earlier to match.
    k_start = int(np.searchsorted(times, t0 + T - 1e-9))
    sl = slice(k_start, k_start + n)
    sl_state = slice(k_start - 1, k_start - 1 + n)
    sl_sensor = sl if s.estimator != "true_state" else sl_state
    R_BM = cube.X_BM.rotation().matrix()
    w = geo.wheel_index
    quat = data["quaternion"].data()[:, sl_sensor]
    theta = np.array([_hinge_angle(q, R_BM) for q in quat.T])
    rate = (R_BM.T @ data["angular_velocity"].data()[:, sl_sensor])[0]
    wheel = data["wheel_speed"].data()[w, sl_sensor]
    x = data["state"].data()
    nq = cube.plant.num_positions()
    th_true = x[cube.pivot_joint.position_start(), sl_state]
    rate_true = x[nq + cube.pivot_joint.velocity_start(), sl_state]
    wheel_true = x[nq + cube.wheel_joints[w].velocity_start(), sl_state]
    y = np.vstack([theta, rate, wheel])
    y_true = np.vstack([th_true, rate_true, wheel_true])
    if s.estimator == "true_state" and s.sensors.noise:
        std = measurement_noise_std(spec)
        rng = np.random.default_rng(int(seed) + 7919)
        y = y + np.array([[std[o]] for o in OUTPUTS]) * rng.standard_normal(y.shape)
    cur = data["current"].data()[w]
    return SysidRun(r=data["r"].data()[0, sl], u=cur[sl], y=y, y_true=y_true, times=times[sl],
                    fallen=bool(data["fallen"].data()[0, -1] > 0.5),
                    max_abs_current=float(np.max(np.abs(cur[k_start:]))),
                    max_tilt=float(np.max(np.abs(th_true[skip_periods * multisine.samples_per_period:]))),
                    simulated_s=float(t_end))


def _hinge_angle(q: np.ndarray, R_BM: np.ndarray) -> float:
    from .control.base import hinge_angle_and_rate, unit_quaternion

    return hinge_angle_and_rate(unit_quaternion(q), np.zeros(3), R_BM)[0]


def _realization_job(args):
    scenario, ms, periods, seed, settle, skip = args
    return simulate_realization(scenario, ms, periods, seed, settle, skip)


# ================================================================================= result


@dataclass
class SysidResult:
    """Everything ``run_sysid`` found; ``summary()`` is the JSON of ``cubli-drake sysid``."""

    scenario: object
    multisines: List[Multisine]
    runs: List[SysidRun]
    frf: FrfEstimate
    fit: EdgeFit
    geometry: EdgeGeometry
    fix: str
    fix_value: float
    identified: EdgeParameters
    whiteness: Dict[str, dict]
    settings: dict
    wall_time_s: float
    transient_periods: int

    def parameters(self) -> Dict[str, dict]:
        """name -> identified, true, relative error, std, unit, fixed."""
        truth = self.geometry.truth.as_dict()
        ident = self.identified.as_dict()
        truth["r_h"] = self.geometry.housing_r
        ident["r_h"] = self.geometry.r_h(self.identified.m_l)
        # The ratios' standard deviations carried to the parameters (scale fixed).
        a, b, c, d = self.fit.ratios
        sa, sb, sc, sd = self.fit.ratio_std
        rel = {"Theta_hat": sa / a, "Theta_w": sb / b, "C_w": sc / c, "m_l": sd / d}
        scale_rel = {"K_m": 0.0, "Theta_w": rel["Theta_w"], "Theta": math.hypot(sa, sb) / (a + b),
                     "m_l": rel["m_l"]}[self.fix]
        std_rel = {
            "K_m": scale_rel,
            "C_w": math.hypot(rel["C_w"], scale_rel),
            "Theta": math.hypot(math.hypot(sa, sb) / (a + b), scale_rel),
            "Theta_w": math.hypot(rel["Theta_w"], scale_rel),
            "m_l": math.hypot(rel["m_l"], scale_rel),
        }
        std_rel[self.fix] = 0.0
        std_rel["r_h"] = std_rel["m_l"] * self.identified.m_l / (self.geometry.housing_mass * ident["r_h"])
        out = {}
        for name in PARAMETER_NAMES:
            x, y = float(ident[name]), float(truth[name])
            out[name] = {
                "identified": x,
                "true": y,
                "rel_error": (x - y) / y,
                "std": abs(x) * std_rel[name],
                "unit": PARAMETER_UNITS[name],
                "fixed": name == self.fix,
            }
        return out

    def ratios(self) -> Dict[str, dict]:
        truth = self.geometry.truth.ratios()
        return {n: {"identified": float(x), "true": float(t), "rel_error": float((x - t) / t),
                    "std": float(s)}
                for n, x, t, s in zip(RATIO_NAMES, self.fit.ratios, truth, self.fit.ratio_std)}

    def rescaled(self, fix: str, value: Optional[float] = None) -> "SysidResult":
        """The same fit with the unobservable scale taken from another parameter."""
        if value is None:
            value = self.geometry.truth.as_dict()[fix]
        p = EdgeParameters.from_ratios(self.fit.ratios, fix, value, self.geometry.truth.gravity)
        return replace(self, fix=fix, fix_value=float(value), identified=p)

    def snr_db(self) -> Dict[str, dict]:
        out = {}
        sines = self.frf.freqs_hz > 0
        for o in self.frf.outputs:
            i = self.frf.index(o)
            s = self.frf.snr_db("noise")[i][sines] if self.frf.var_noise is not None else None
            t = self.frf.snr_db("total")[i][sines] if self.frf.var_total is not None else None
            out[o] = {
                "noise_min_db": float(np.min(s)) if s is not None else None,
                "noise_median_db": float(np.median(s)) if s is not None else None,
                "total_min_db": float(np.min(t)) if t is not None else None,
                "total_median_db": float(np.median(t)) if t is not None else None,
            }
        return out

    def true_model_cost(self) -> float:
        return ml_cost(self.frf, self.geometry.truth.ratios(), self.fit.outputs, self.fit.weighting)

    def summary(self) -> dict:
        params = self.parameters()
        free = [n for n in PARAMETER_NAMES if not params[n]["fixed"]]
        worst = max(abs(params[n]["rel_error"]) for n in free)
        return {
            "scenario": getattr(self.scenario, "name", ""),
            "robot": self.scenario.robot,
            "pivot": self.scenario.plant.pivot,
            "estimator": self.scenario.estimator,
            "controller": self.scenario.controller.type,
            "excitation": dict(self.settings),
            "parameters": params,
            "identifiable_ratios": self.ratios(),
            "scale_fixed_by": {"parameter": self.fix, "value": self.fix_value,
                               "why": "G(s) from the current u is invariant to scaling K_m, C_w, "
                                      "Theta, Theta_w, m l together; one must be known"},
            "max_rel_error_identified": worst,
            "within_5_percent": bool(worst <= 0.05),
            "snr_db": self.snr_db(),
            "fit": {
                "outputs": list(self.fit.outputs),
                "weighting": self.fit.weighting,
                "cost": self.fit.cost,
                "dof": self.fit.dof,
                "expected_cost": self.fit.dof / 2,
                "normalized_cost": self.fit.normalized_cost,
                "true_parameter_cost": self.true_model_cost(),
                "starts": self.fit.starts,
            },
            "whiteness": self.whiteness,
            "residual_white": bool(all(w["passed"] for w in self.whiteness.values())),
            "max_abs_current_A": max(r.max_abs_current for r in self.runs),
            "max_tilt_deg": math.degrees(max(r.max_tilt for r in self.runs)),
            "fallen": bool(any(r.fallen for r in self.runs)),
            "dc_line": self.dc_line(),
            "simulated_s": self.simulated_s,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.simulated_s / self.wall_time_s if self.wall_time_s > 0 else None,
        }

    @property
    def simulated_s(self) -> float:
        return float(sum(r.simulated_s for r in self.runs))

    def dc_line(self) -> Optional[dict]:
        """The DC line of the wheel speed: mean current and wheel speed, G_3(0) = K_m / C_w."""
        if not np.any(self.frf.freqs_hz == 0):
            return None
        i = self.frf.index("wheel_speed")
        # The DFT scaling is 2 / N, and the alignment to the reference flips the DC line's
        # sign for a negative offset.
        k = 0.5 * math.copysign(1.0, self.settings["dc_offset_A"])
        return {
            "dc_offset_A": self.settings["dc_offset_A"],
            "mean_current_A": float(self.frf.U_R[0].real * k),
            "mean_wheel_speed_rad_s": float(self.frf.Y_R[i, 0].real * k),
            "G3_0_measured": float(self.frf.G[i, 0].real),
            "G3_0_model": float(self.fit.model[self.fit.outputs.index("wheel_speed"), 0].real)
            if "wheel_speed" in self.fit.outputs else None,
            "G3_0_true": float(1.0 / self.geometry.truth.ratios()[2]),
        }


def run_sysid(
    path_or_scenario,
    realizations: int = PAPER_REALIZATIONS,
    periods: int = PAPER_PERIODS,
    period_s: float = DEFAULT_PERIOD_S,
    f_min: float = PAPER_F_MIN_HZ,
    f_max: float = PAPER_F_MAX_HZ,
    amplitude: float = DEFAULT_AMPLITUDE_A,
    dc_offset: float = DEFAULT_DC_OFFSET_A,
    transient_periods: int = 1,
    settle_s: float = DEFAULT_SETTLE_S,
    seed: Optional[int] = None,
    fix: str = "K_m",
    fix_value: Optional[float] = None,
    fit_outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
    weighting: str = "auto",
    initial_guess: Optional[Sequence[float]] = None,
    workers: int = 1,
    progress: bool = False,
) -> SysidResult:
    """Paper 001 section IV on a scenario file (or a loaded ``Scenario``).

    The scenario gives the closed loop (robot, hinge plant, estimator and sensors, LQR);
    the sysid settings are these arguments, defaulting to the paper's: ``realizations``
    R = 4 and ``periods`` P = 7 of a ``period_s`` = 10 s flat multisine on the 0.1 Hz grid
    from ``f_min`` 0.1 to ``f_max`` 5 Hz, ``amplitude`` [A] per line, plus ``dc_offset``
    [A] (a DC line: the wheel then runs at a mean speed and the DC line of the wheel speed
    measures C_w / K_m directly; 0 turns it off).  Each realization is its own run:
    start-up (the scenario's hold and controller start; the DC line comes on there),
    ``settle_s``, then ``transient_periods`` discarded periods and P analysed ones: with
    the defaults 4 x (1 + 3 + 80) s = 336 s simulated, ~2 min on one core.  The scenario's
    ``duration`` is not used.  ``seed``: phases and
    sensor noise (default the scenario's sensors.seed).  ``fix``/``fix_value``: the
    parameter that sets the unobservable scale (module docs; default K_m at the spec's
    value).  ``fit_outputs``: which of theta, theta_dot, wheel_speed eq. (31) sums over;
    ``weighting``: ``total`` (eq. 30 from the spread over realizations, the paper's),
    ``noise`` (eqs. 27-28, the spread over periods) or ``auto`` (default): ``total`` from
    R >= 4 on, else ``noise``, since the total variance of R = 2 or 3 realizations has so
    few degrees of freedom that 1 / sigma^2 weights a few lines arbitrarily high.
    ``initial_guess``: the four ratios the fit starts from (default: the nominal ones
    x 1.5, 0.7, 2, 0.8, i.e. not the answer; see ``fit_edge_model``).  ``workers`` > 1
    runs realizations in parallel (spawned) processes; a calling script then needs the
    ``if __name__ == "__main__":`` guard.  Raises SysidError for a scenario that is not
    the edge closed loop (hinge, upright, lqr, motor on, no jump or disturbances).
    """
    from .scenario import Scenario, load_scenario

    start = time.perf_counter()
    s = path_or_scenario if isinstance(path_or_scenario, Scenario) else load_scenario(path_or_scenario)
    _check_scenario(s)
    if realizations < 1 or periods < 1 or transient_periods < 0:
        raise SysidError(f"realizations {realizations}, periods {periods} must be >= 1 and "
                         f"transient_periods {transient_periods} >= 0")
    if weighting == "auto":
        weighting = "total" if realizations >= AUTO_TOTAL_MIN_R else "noise"
    if weighting == "total" and realizations < 2:
        raise SysidError("weighting 'total' needs realizations >= 2 (eq. 29); use 'noise'")
    if weighting == "noise" and periods < 2:
        raise SysidError("weighting 'noise' needs periods >= 2 (eq. 27)")
    if fix not in SCALE_CHOICES:
        raise SysidError(f"fix: {fix!r} is not one of {', '.join(SCALE_CHOICES)}")
    seed = s.sensors.seed if seed is None else int(seed)
    T = s.controller.period
    rng = np.random.default_rng(seed)
    ms = [random_phase_multisine(f_min, f_max, period_s, T, amplitude, rng, dc=dc_offset)
          for _ in range(realizations)]
    total_periods = transient_periods + periods
    jobs = [(s, m, total_periods, seed + 1000 * i, settle_s, transient_periods) for i, m in enumerate(ms)]
    from .parallel import run_parallel

    runs = run_parallel(_realization_job, jobs, processes=max(1, min(workers, realizations)),
                        progress=progress, label=f"sysid: {realizations} realizations")
    N = ms[0].samples_per_period
    lines = np.concatenate([[0], ms[0].lines]) if dc_offset != 0 else ms[0].lines
    frf = estimate_frf(np.array([r.r for r in runs]), np.array([r.u for r in runs]),
                       np.array([r.y for r in runs]), N, lines, periods,
                       skip_periods=transient_periods, outputs=OUTPUTS, sample_time=T)
    geo = edge_geometry(s.robot, s.plant.gravity)
    x0 = (np.asarray(initial_guess, float) if initial_guess is not None
          else geo.truth.ratios() * np.array([1.5, 0.7, 2.0, 0.8]))
    fit = fit_edge_model(frf, fit_outputs, weighting, initial=x0)
    value = geo.truth.as_dict()[fix] if fix_value is None else float(fix_value)
    ident = EdgeParameters.from_ratios(fit.ratios, fix, value, geo.truth.gravity)
    white = {o: whiteness_test(fit.sine_residual(o)) for o in fit.outputs}
    settings = {"realizations": realizations, "periods": periods, "period_s": period_s,
                "f_min_hz": float(ms[0].freqs_hz[0]), "f_max_hz": float(ms[0].freqs_hz[-1]),
                "lines": int(len(ms[0].lines)), "amplitude_A": amplitude, "dc_offset_A": dc_offset,
                "rms_A": ms[0].rms, "transient_periods": transient_periods,
                "sample_time_s": T, "seed": seed,
                "injected": "added to the controller's current command at the motor input (Fig. 7)",
                "measurement": ("estimator and sensor models in the loop" if s.estimator != "true_state"
                                else ("true state + Gaussian noise on the logged outputs"
                                      if s.sensors.noise else "true state, noise-free"))}
    return SysidResult(scenario=s, multisines=ms, runs=runs, frf=frf, fit=fit, geometry=geo, fix=fix,
                       fix_value=value, identified=ident, whiteness=white, settings=settings,
                       wall_time_s=time.perf_counter() - start, transient_periods=transient_periods)


# ================================================================================= figure


def plot_bode(result: SysidResult, path, output: str = "theta_dot", title: Optional[str] = None) -> Path:
    """Paper Fig. 8 for ``output`` (default G_2): |G_hat| (green), sigma_G total (red),
    sigma_G noise (light blue), the fitted model (blue markers), |G_hat - G(eta)| (purple
    markers), in dB over frequency; below, the phase of G_hat and of the model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frf = result.frf
    i = frf.index(output)
    k = frf.freqs_hz > 0  # a log axis: the DC line is left out
    f = frf.freqs_hz[k]
    G = frf.G[i, k]
    Gm = edge_frf(result.fit.ratios, f, frf.sample_time, [output])[0]

    def db(x):
        return 20 * np.log10(np.abs(x))

    fig, (ax, axp) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    ax.semilogx(f, db(G), "-", color="tab:green", lw=2, label=r"$\hat G$ (measured FRF)")
    if frf.var_total is not None:
        ax.semilogx(f, 10 * np.log10(frf.var_total[i, k]), "-", color="tab:red", lw=1.5,
                    label=r"$\hat\sigma_{G}$ total (noise + nonlinear)")
    if frf.var_noise is not None:
        ax.semilogx(f, 10 * np.log10(frf.var_noise[i, k]), "-", color="lightskyblue", lw=1.5,
                    label=r"$\hat\sigma_{G,n}$ noise")
    ax.semilogx(f, db(Gm), "o", color="tab:blue", ms=4, mfc="none", label=r"$G(\hat\eta)$ ML fit")
    ax.semilogx(f, db(G - Gm), "s", color="tab:purple", ms=3, label=r"$|\hat G - G(\hat\eta)|$")
    ax.set_ylabel(f"magnitude [dB re 1 {OUTPUT_UNITS[output]}]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    name = {"theta": "G_1", "theta_dot": "G_2", "wheel_speed": "G_3"}[output]
    st = result.settings
    ax.set_title(title or (f"{result.scenario.robot} on its edge: ${name}$ "
                           f"(R = {st['realizations']}, P = {st['periods']}, "
                           f"{st['amplitude_A']:g} A per line)"), fontsize=10)
    axp.semilogx(f, np.degrees(np.unwrap(np.angle(G))), "-", color="tab:green", lw=2)
    axp.semilogx(f, np.degrees(np.unwrap(np.angle(Gm))), "o", color="tab:blue", ms=4, mfc="none")
    axp.set_ylabel("phase [deg]")
    axp.set_xlabel("frequency [Hz]")
    axp.grid(True, which="both", alpha=0.3)
    from .viz import save_figure

    return save_figure(fig, path, dpi=120)


def make_figure(path=None, scenario=None, **kwargs) -> Tuple[Path, dict]:
    """docs/figures/cubli_eth_sysid_bode.png from diagrams/cubli_eth_edge_sysid.yaml
    with the paper's R = 4, P = 7 (about a minute); returns (path, summary)."""
    from .scenario import diagrams_dir

    root = Path(__file__).resolve().parent.parent
    path = Path(path) if path else root / "docs" / "figures" / "cubli_eth_sysid_bode.png"
    scenario = scenario or diagrams_dir() / "cubli_eth_edge_sysid.yaml"
    result = run_sysid(scenario, **kwargs)
    return plot_bode(result, path), result.summary()


if __name__ == "__main__":  # python -m cubli_drake.sysid [out.png]: the docs figure
    import json
    import os

    out, summary = make_figure(sys.argv[1] if len(sys.argv) > 1 else None, progress=True,
                               workers=min(4, os.cpu_count() or 1))
    print(json.dumps({"figure": str(out), **summary}, indent=1))
