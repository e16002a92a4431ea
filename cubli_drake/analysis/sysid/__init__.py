"""Frequency-domain system identification on the edge (paper 001 section IV).

The procedure of Gajamohan et al. 2013, section IV, on the simulated cube:

1. The cube balances on its edge (the hinge pivot) under the nominal edge LQR
   (``cubli_drake.control.lqr``, designed from the plant's linearization).  A
   random-phase multisine ``r`` (eq. 25, ``multisine``) is added to the controller's
   current command at the motor input, as in Fig. 7: the motor is driven by
   ``tau_cmd + K_m r``, so ``r`` is a current [A] (the scenario's ``excitation``, the
   ``TableExcitation`` law; ``experiment``).  Logged at the controller rate (200 Hz),
   sample-aligned: the input ``u`` = the motor driver's current (what the wheel actually
   gets, K_m u N m), and the outputs ``theta`` (tilt about the edge from the estimator's
   attitude), ``theta_dot`` (the estimator's rate: the mean of the six MPU-6050 gyros,
   start-up bias removed) and ``wheel_speed`` (the motor driver's speed of the wheel on
   the edge axis, noise 0.5 rad/s).  So the noise is the sensor models'
   (``cubli_drake.laws.imu``, ``cubli_drake.station``), in the loop.  With the
   ``!TrueState`` estimator the true signals are logged instead and Gaussian noise of
   the same sizes (``measurement_noise_std``) is added afterwards.
2. The FRF ``G_hat = Y_R / U_R`` (eq. 26, ``frf``) from R realizations of P periods,
   with each realization's spectra phase-aligned to its reference, its noise variance
   (eqs. 27, 28, carried to G as in eq. 30) and its total variance (eqs. 29, 30).
3. The maximum-likelihood fit (eq. 31, ``fit``) of the edge model (eqs. 21, 23, 24;
   ``model``) to G_2 and G_3 (``theta_dot``, ``wheel_speed``).  G_1 is estimated and
   plotted but not fitted by default: the estimator's tilt is a filter of the same gyros
   (plus the accelerometers below its 2 rad/s crossover, and a sample later), so it adds
   no independent information and its errors are correlated with G_2's.
4. A whiteness test of the normalized fit residual across frequency.

The edge model and what it can identify
---------------------------------------
``cubli_drake.model.reduced.EdgeModel`` in units of K_m (``EdgeModel.from_ratios``):
state x = (theta, theta_dot, theta_w_dot) (tilt, tilt rate, wheel speed relative to the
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
the model exactly (``cubli_drake.model.linear.zoh``); the fit uses ``G(e^{j w T})`` of
``(A_d, B_d)``.  (The shipped sysid scenario's plant is continuous, so the ZOH is exact;
noise-free, every ratio comes back to 0.1 %.)

Modules: ``multisine`` (eq. 25), ``frf`` (eqs. 26-30), ``model`` (the ratios, the
parameters, the plant's true values), ``fit`` (eq. 31, whiteness), ``experiment`` (the
simulated closed loop, through ``cubli_drake.scenario.builder.build``), ``result``
(``SysidResult``), ``run`` (``run_sysid``), ``figure`` (Fig. 8).

Usage::

    result = run_sysid("diagrams/cubli_eth_edge_sysid.yaml")     # paper's R = 4, P = 7
    result.summary()["parameters"]      # name -> {"identified": x, "true": y, ...}
    plot_bode(result, "out/cubli_eth_sysid_bode.png")            # like paper Fig. 8
"""

from .errors import SysidError
from .experiment import (
    DEFAULT_SETTLE_S,
    SysidRun,
    check_scenario,
    measurement_noise_std,
    simulate_realization,
)
from .figure import make_figure, plot_bode
from .fit import (
    DC_OUTPUTS,
    DEFAULT_FIT_OUTPUTS,
    WHITENESS_MIN_INSIDE,
    EdgeFit,
    fit_edge_model,
    ml_cost,
    whiteness_test,
)
from .frf import FrfEstimate, estimate_frf, period_spectra
from .model import (
    OUTPUT_UNITS,
    OUTPUTS,
    PARAMETER_NAMES,
    PARAMETER_UNITS,
    RATIO_NAMES,
    SCALE_CHOICES,
    EdgeGeometry,
    EdgeParameters,
    edge_frf,
    edge_geometry,
    edge_state_space,
)
from .multisine import (
    DEFAULT_AMPLITUDE_A,
    DEFAULT_PERIOD_S,
    PAPER_F_MAX_HZ,
    PAPER_F_MIN_HZ,
    Multisine,
    random_phase_multisine,
)
from .result import SysidResult
from .run import (
    AUTO_TOTAL_MIN_R,
    DEFAULT_DC_OFFSET_A,
    PAPER_PERIODS,
    PAPER_REALIZATIONS,
    run_sysid,
)

__all__ = [
    "run_sysid", "SysidResult", "plot_bode", "make_figure", "random_phase_multisine", "Multisine",
    "period_spectra", "estimate_frf", "FrfEstimate", "edge_state_space", "edge_frf",
    "EdgeParameters", "EdgeGeometry", "edge_geometry", "ml_cost", "fit_edge_model", "EdgeFit",
    "whiteness_test", "measurement_noise_std", "simulate_realization", "check_scenario", "SysidRun",
    "SysidError",
    "PAPER_F_MIN_HZ", "PAPER_F_MAX_HZ", "PAPER_REALIZATIONS", "PAPER_PERIODS", "DEFAULT_PERIOD_S",
    "DEFAULT_AMPLITUDE_A", "AUTO_TOTAL_MIN_R", "DEFAULT_SETTLE_S", "DEFAULT_DC_OFFSET_A",
    "WHITENESS_MIN_INSIDE", "OUTPUTS", "OUTPUT_UNITS", "DEFAULT_FIT_OUTPUTS", "DC_OUTPUTS",
    "RATIO_NAMES", "PARAMETER_NAMES", "PARAMETER_UNITS", "SCALE_CHOICES",
]
