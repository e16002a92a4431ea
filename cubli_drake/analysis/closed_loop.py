"""Closed-loop verification of a scenario's controller: linear plant + controller.

``closed_loop_analysis(scenario)`` linearizes the loop the simulation closes (the plant on
the scenario's pivot at its equilibrium, the motor model, and the controller exactly as
``cubli_drake.diagram`` builds it) twice:

Continuous loop (``closed_loop_eigenvalues``)
    x' = A x + B u from Drake's ``Linearize`` of the continuous plant
    (``cubli_drake.analysis.linearize``, with the joint damping of the simulation), with the
    motor's linear map folded in; the controller is its torque Jacobian u = Du x + Dz z and
    its internal discrete states z (PID sums and previous errors, LQR integrators) enter
    through their continuous equivalent z' = (z[k+1] - z[k]) / T = (Fx x + (Fz - I) z) / T.
    An approximation: it ignores the zero-order hold and the sampling (the loop as if the
    controller ran infinitely fast).

Sampled-data loop (``discrete_eigenvalues``), the loop that actually runs
    The continuous plant discretized exactly (zero-order hold, ``control.lqr.zoh``) over
    the controller period T, with the controller's tick map (torque and next internal
    state) and the timing of the simulation, measured on the Drake diagram (drake 1.51
    and 1.58) and modelled exactly:

    - The controller ticks at t_k = k T and holds its torque; the discrete plant steps at
      t = j h (h = plant.time_step, 1 ms of the 5 ms period in the shipped scenarios).
    - With ``PlantConfig.use_sampled_output_ports`` (the default) the plant's step is an
      unrestricted update, which Drake runs *before* the discrete updates of the same
      instant: at t_k the plant first steps to x(t_k + h) with the old torque, then the
      controller's tick reads that state.  Its torque acts from t_k + h (the plant's next
      step) to t_{k+1} + h.  So relative to its own sample the torque acts at once and for
      exactly one period: the loop is sampled at t_k + h with no delay, d = 0.
    - Without sampled output ports the plant's step and the tick at t_k both read the
      state at t_k; the torque then acts from t_k + h: a delay of d = h.
    - A continuous plant: d = 0.

    Over one period, with G(t) = int_0^t e^{A s} ds B,

        x[k+1] = e^{A T} x[k] + e^{A (T - d)} G(d) u[k-1] + G(T - d) u[k],

    so the held torque u[k-1] is a state of the loop when d > 0.  ``discretization="drake"``
    replaces the ZOH by Drake's own discrete plant step (``linearize(time_step=h)``)
    repeated T / h times; that model reproduces the simulated diagram to ~1e-8 relative
    (``tests/test_closed_loop.py``), which pins the timing down; the default ZOH model
    differs from the simulation only by the discrete plant's integration error (~0.5 %
    over 1 s at h = 1 ms).

Controller linearization
    The scenario's own controller law (``cubli_drake.scenario.builder.scenario_controller``,
    the object the simulation runs), differentiated by AutoDiffXd through one tick
    (``Law.update``): its torque and its next internal state with respect to the plant
    state, mapped to the controller's inputs by the true-state law
    (``cubli_drake.laws.estimators.TrueState``, itself differentiated), and to the law's
    internal states (``Law.internal_states``).  The controller first ticks twice at the
    equilibrium so that what it latches on its first sample (the LQR's and the feedback
    linearization's yaw offset, the PID's "primed" flag) is set, and the linearization is
    taken around that state.  Latched values are parameters, not states.  No finite
    differences: a sign(w) friction compensation has zero slope, as in the "turning"
    convention below.

Estimators, sensor noise, encoder quantization and the wheel-speed observer are not part
of this analysis: the controller is fed the true state.  Saturations are inactive at the
equilibrium and are not modelled.

Motor
    The motor model of the scenario (``station.drive.motor_law``) differentiated at zero
    command and zero wheel speed: delivered torque = Dc command + Dw wheel speed.  cube1d
    (voltage motor, compensated driver): Dc = 1, Dw = 0 (the driver cancels the back-EMF;
    the viscous friction is the plant's joint damping).  cubli_eth and cubli_usp (torque
    motors): Dc = 1, Dw = 0 but for the Coulomb friction:

Coulomb friction (cubli_usp, tau_c = 2.46e-3 N m; ``coulomb=``)
    The simulation smooths sign(w) tau_c into tanh(w / w_s) tau_c with w_s = 0.1 rad/s
    (a numerical regularization), whose slope at w = 0 is a damping tau_c / w_s = 0.0246
    N m s/rad, 197 1/s on a wheel: not small, and an artefact of w_s.  ``"turning"`` (the
    default) linearizes Coulomb friction for a turning wheel (|w| > 20 w_s, which the
    balancing loop reaches within a fraction of a second): a constant torque, zero slope;
    so is a controller's sign(w) tau_c compensation (the feedback linearization's), which
    has no derivative at w = 0: the pair cancels.  ``"band"`` keeps the slope at w = 0 (valid
    only while every wheel stays inside the band; not defined with a compensating
    controller).  Finding: cubli_usp's edge LQR, designed without friction, is unstable
    with that damping on its wheels (a real pole at +5.5 1/s), so the nonlinear loop
    leaves w = 0 and settles at the nearby equilibrium where the wheel turns at
    w* ~ 1.18 rad/s and its motor torque carries the friction (tilt -> 0); the "turning"
    linearization is the one valid there, and it is stable.
    The viscous and drag parts are kept (their compensation, where present, cancels them).

The verdict (``stable``)
    The closed-loop matrix M (continuous or sampled-data) is split by its Kalman
    decomposition with respect to the loop's break point at the actuators (input: the
    torque injected before the plant, every channel; output: the controller's torque):

    - the controllable and observable part: the modes the feedback acts on;
    - uncontrollable modes: no wheel torque reaches them (left eigenvector w with
      w^T B = 0); at s = 0 they are conserved quantities, e.g. the angular momentum about
      the vertical on the corner (and its integral), which no feedback of any kind moves;
    - unobservable modes: neither the controller nor any state it reads sees them; at
      s = 0 they are pure integrators the controller ignores, e.g. a wheel angle or the yaw
      under LQR, which settle to a constant when the rest converges.

    ``stable`` is True iff every mode of the sampled-data loop is strictly stable
    (|z| < 1 - 1e-6 T), except modes at z = 1 that are uncontrollable or unobservable in
    that sense (a cluster of such modes within 1e-4 T of z = 1 whose mean is within 1e-6 T:
    a Jordan block's computed eigenvalues split by ~sqrt(round-off)); those are listed in
    ``marginal_modes`` with their kind and meaning and do not make ``stable`` false.  A mode
    at z = 1 that the feedback acts on, or any other mode on or outside the unit circle,
    makes ``stable`` false (listed in ``unstable_modes``).  ``stable_continuous`` is the
    same verdict for the continuous loop (strictly stable: Re s < -1e-6 1/s; marginal:
    at s = 0 in the same sense).  ``stable`` is the sampled-data verdict: that loop is the
    one that runs.

Margins (per loop: one per wheel channel; ``margins`` of the sampled-data loop,
``continuous_margins`` of the continuous one)
    Break the loop at wheel i's torque, the other channels closed; T_i is the transfer
    from a torque injected at channel i (into the hold) to the torque the controller
    commands on channel i, and L_i = -T_i the return ratio (the closed loop is
    1 + L_i = 0), evaluated at s = j w (continuous) or z = e^{j w T} (sampled, w up to
    the Nyquist frequency pi / T).  The plant is open-loop unstable, so "margin" follows
    the Nyquist criterion: the closed loop with the channel's gain scaled by k changes
    stability exactly when L_i(jw) passes through -1/k, i.e. at the phase crossovers
    (L real and negative, including w = 0 and w = pi / T), k = -1 / L_i(jw_pc).  With the
    nominal loop stable, the stable range of k containing 1 is bounded by the crossings
    nearest below and above 1:

    - ``gain_margin_db`` = 20 log10 k_upper (the gain increase that destabilizes; None if
      none does),
    - ``gain_reduction_margin_db`` = 20 log10 k_lower (negative: the gain decrease that
      destabilizes, which every loop through the unstable tilt has; None if none does),
    - ``phase_margin_deg``: at each gain crossover (|L| = 1) the phase 180 + arg L wrapped
      to (-180, 180]: the phase lag (> 0) or lead (< 0) that puts L on -1; the smallest in
      magnitude is reported, with every crossover listed,
    - ``delay_margin_s``: the smallest extra time delay that destabilizes, min over the
      gain crossovers of ((180 + arg L) mod 360) / w_gc (for the sampled loop an extra
      delay of a fraction of a period is modelled as the phase lag e^{-j w tau}),
    - the open-loop unstable poles of L_i (the Nyquist count) and, for each gain bound, a
      check: the loop is stable at 0.995 k_upper (1.005 k_lower) and unstable beyond.

Usage::

    from cubli_drake.analysis.closed_loop import closed_loop_analysis
    result = closed_loop_analysis("diagrams/cube1d_edge_lqr.yaml")
    result.stable, result.summary()["margins"]
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Union

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.systems.framework import DiagramBuilder

from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff

from ..laws.estimators import TrueState
from ..model.linear import controllable_basis, linearize, state_names, zoh
from ..model.plant import GRAVITY, PlantConfig, add_cube_plant, build_cube_diagram
from ..model import scalar
from ..scenario.builder import actuation_delay_steps, plant_robot, resolve_robot, scenario_controller
from ..scenario.schema import Scenario, load_scenario
from .linear import AnalysisError

# Modes within this of s = 0 [1/s] (|z - 1| <= ZERO_TOL * T) are "at the origin"; strictly
# stable means Re s < -ZERO_TOL (|z| < 1 - ZERO_TOL * T).
ZERO_TOL = 1e-6
# Non-minimal modes this close to s = 0 [1/s] are tested together (``_verdict``).
CLUSTER_TOL = 1e-4
# Rank tolerance of the Kalman decomposition of the closed loop (genuine couplings are
# > 1e-6 relative here).
DECOMPOSITION_RTOL = 1e-8
FREQUENCY_POINTS = 3000
COULOMB_MODES = ("turning", "band")
DISCRETIZATIONS = ("zoh", "drake")


MEANINGS = {
    "conserved": ("uncontrollable: no wheel torque changes w^T x (left_vector), a conserved "
                  "quantity such as the angular momentum about the vertical (or its "
                  "integral); no feedback can move this mode"),
    "ignored_integrator": ("unobservable: a pure integrator (right_vector) that the "
                           "controller does not read and no state it reads depends on, "
                           "such as a wheel angle or the yaw; it settles to a constant "
                           "when the rest converges"),
}


# ----------------------------------------------------------------------------- results


@dataclass
class LoopMargins:
    """Gain and phase margins of one loop (one wheel channel); see the module docstring."""

    channel: int
    name: str
    gain_margin_db: Optional[float]  # upper; None: no gain increase destabilizes
    gain_reduction_margin_db: Optional[float]  # lower (<= 0); None: no decrease does
    phase_margin_deg: Optional[float]  # None: |L| never crosses 1
    delay_margin_s: Optional[float]
    phase_crossovers_rad_s: List[float] = field(default_factory=list)
    phase_crossover_gains: List[float] = field(default_factory=list)  # k = -1 / L there
    gain_crossovers_rad_s: List[float] = field(default_factory=list)
    gain_crossover_phase_margins_deg: List[float] = field(default_factory=list)
    open_loop_unstable_poles: int = 0
    verified: bool = True  # the eigenvalue check of each gain bound
    k_upper: Optional[float] = None
    k_lower: Optional[float] = None
    nominal_stable: bool = True  # False: the loop is unstable and the margins are None

    def summary(self) -> dict:
        def f(v):
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "channel": self.channel,
            "name": self.name,
            "gain_margin_db": f(self.gain_margin_db),
            "gain_reduction_margin_db": f(self.gain_reduction_margin_db),
            "phase_margin_deg": f(self.phase_margin_deg),
            "delay_margin_s": f(self.delay_margin_s),
            "phase_crossovers_rad_s": [float(w) for w in self.phase_crossovers_rad_s],
            "phase_crossover_gains": [float(k) for k in self.phase_crossover_gains],
            "gain_crossovers_rad_s": [float(w) for w in self.gain_crossovers_rad_s],
            "gain_crossover_phase_margins_deg": [float(p) for p in self.gain_crossover_phase_margins_deg],
            "open_loop_unstable_poles": int(self.open_loop_unstable_poles),
            "verified": bool(self.verified),
            "nominal_stable": bool(self.nominal_stable),
        }


@dataclass
class Decomposition:
    """The Kalman decomposition of a closed loop M with respect to (Bu, Cu)."""

    minimal: np.ndarray  # eigenvalues the feedback acts on
    uncontrollable: np.ndarray
    unobservable: np.ndarray  # controllable but unobservable
    unc_left: np.ndarray  # (n, k) left eigenvectors of the uncontrollable modes
    unobs_right: np.ndarray  # (n, k) right eigenvectors of the unobservable modes


@dataclass
class ClosedLoopResult:
    """What ``closed_loop_analysis`` found.  Matrices are in the deviation coordinates of
    ``state_names`` (plant, then controller internal states; the sampled-data loop adds
    the held torques ``held_torque_i`` when the delay is > 0)."""

    scenario: str
    robot: str
    pivot: str  # of the linear model (a free pivot is analysed on its rigid equivalent)
    equilibrium: str
    controller_type: str
    period: float  # T [s]
    delay: float  # d [s], when a tick's torque starts acting after the tick
    plant_state_names: List[str]
    internal_state_names: List[str]
    channel_names: List[str]
    A: np.ndarray  # continuous plant with the motor's linear map
    B: np.ndarray  # plant input: the commanded wheel torques [N m]
    Du: np.ndarray  # controller: torque = Du x + Dz z
    Dz: np.ndarray
    Fx: np.ndarray  # controller: z[k+1] = Fx x + Fz z
    Fz: np.ndarray
    A_closed: np.ndarray  # continuous loop
    Phi_closed: np.ndarray  # sampled-data loop over one period
    Phi_open: np.ndarray  # sampled-data loop with every channel open (input: torque into the hold)
    Gamma_open: np.ndarray
    C_open: np.ndarray  # the controller's torque from the sampled-data state
    eigenvalues: np.ndarray  # continuous loop, s
    discrete_eigenvalues: np.ndarray  # sampled-data loop, z
    stable: bool
    stable_continuous: bool
    marginal_modes: List[dict]
    discrete_marginal_modes: List[dict]
    unstable_modes: List[complex]  # of the sampled-data loop, as z
    margins: List[LoopMargins]
    continuous_margins: List[LoopMargins]
    motor: Dict[str, list] = field(default_factory=dict)
    note: str = ""
    controller: object = None  # the controller law analysed (not in the summary)

    @property
    def state_names(self) -> List[str]:
        return self.plant_state_names + self.internal_state_names

    @property
    def discrete_state_names(self) -> List[str]:
        held = [f"held_torque_{n}" for n in self.channel_names] if self.delay > 0 else []
        return self.state_names + held

    @property
    def state_dim(self) -> int:
        return self.A_closed.shape[0]

    def discrete_eigenvalues_s(self) -> np.ndarray:
        """The sampled-data loop's eigenvalues mapped to s = log(z) / T (z = 0: -inf)."""
        z = self.discrete_eigenvalues.astype(complex)
        out = np.full(z.shape, complex(-np.inf, 0.0))
        nz = np.abs(z) > 0
        out[nz] = np.log(z[nz]) / self.period
        return out

    def simulate(self, x0: Sequence[float], steps: int) -> np.ndarray:
        """The sampled-data loop's plant states at the ticks t_k = k T, k = 0..steps, from
        a plant-state deviation x0 at t = 0 (controller internal states at their latched
        values, held torque zero: a controller that has not ticked yet).  (steps + 1, n)."""
        n = len(self.plant_state_names)
        x0 = np.asarray(x0, float)
        if x0.shape != (n,):
            raise ValueError(f"x0: needs {n} plant-state deviations ({self.plant_state_names}), got shape {x0.shape}")
        X = np.zeros(self.Phi_closed.shape[0])
        X[:n] = x0
        out = [X[:n].copy()]
        for _ in range(int(steps)):
            X = self.Phi_closed @ X
            out.append(X[:n].copy())
        return np.array(out)

    def summary(self) -> dict:
        """A JSON-able dict (the documented keys of ``cubli-drake analyze --json``, and more)."""
        s_disc = self.discrete_eigenvalues_s()
        return {
            "scenario": self.scenario,
            "robot": self.robot,
            "pivot": self.pivot,
            "equilibrium": self.equilibrium,
            "controller": self.controller_type,
            "period": self.period,
            "delay_s": self.delay,
            "state_dim": int(self.state_dim),
            "state_names": self.state_names,
            "closed_loop_eigenvalues": _pairs(self.eigenvalues),
            "stable": bool(self.stable),
            "stable_continuous": bool(self.stable_continuous),
            "marginal_modes": self.discrete_marginal_modes,
            "continuous_marginal_modes": self.marginal_modes,
            "unstable_modes": _pairs(self.unstable_modes),
            "discrete_state_dim": int(self.Phi_closed.shape[0]),
            "discrete_eigenvalues": _pairs(self.discrete_eigenvalues),
            "discrete_eigenvalues_s": [[_finite(e.real), _finite(e.imag)] for e in s_disc],
            "spectral_radius": float(np.max(np.abs(self.discrete_eigenvalues))),
            "margins": [m.summary() for m in self.margins],
            "continuous_margins": [m.summary() for m in self.continuous_margins],
            "motor": self.motor,
            "controller_gain": {"states": self.plant_state_names,
                                "Du": self.Du.tolist(), "Dz": self.Dz.tolist()},
            "note": self.note,
        }


def _finite(v: float) -> Optional[float]:
    return float(v) if math.isfinite(v) else None


def _pairs(ev) -> List[List[float]]:
    return [[float(np.real(e)), float(np.imag(e))] for e in _sorted(ev)]


def _sorted(ev) -> np.ndarray:
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, ev.real))]


# ---------------------------------------------------------------------- the analysis


def closed_loop_analysis(
    scenario: Union[Scenario, str, Path],
    *,
    controller=None,
    delay: Optional[float] = None,
    coulomb: str = "turning",
    discretization: str = "zoh",
    frequency_points: int = FREQUENCY_POINTS,
) -> ClosedLoopResult:
    """Linearize the scenario's closed loop (continuous and sampled-data), decide
    stability and compute per-channel margins; see the module docstring.

    ``controller``: a controller law to analyse instead of the scenario's (same inputs,
    e.g. with modified gains; ``cubli_drake.laws``).  ``delay``: when a tick's torque starts acting after the
    state it was computed from [s], in [0, T); None = the simulation's (module docstring:
    0 with the default sampled output ports or a continuous plant, else plant.time_step;
    plus the scenario's ``perturbation.actuation_delay``).
    ``coulomb``: how the wheels' Coulomb friction is linearized (module docstring):
    ``"turning"`` (a constant torque, zero slope: the wheel turning outside the smoothing
    band) or ``"band"`` (the slope tau_c / w_s of the smoothed friction at w = 0).
    ``discretization`` of the plant in the sampled-data loop: ``"zoh"`` (the continuous
    plant, exact zero-order hold over the period) or ``"drake"`` (Drake's own discrete
    plant step at the scenario's plant.time_step h, repeated T / h times, the first
    ``delay / h`` steps with the previous torque: the simulated loop, step for step).
    """
    if coulomb not in COULOMB_MODES:
        raise ValueError(f"coulomb: {coulomb!r} is not one of {', '.join(COULOMB_MODES)}")
    if discretization not in DISCRETIZATIONS:
        raise ValueError(f"discretization: {discretization!r} is not one of {', '.join(DISCRETIZATIONS)}")
    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    where = s.source or s.name or "scenario"
    if s.controller.kind == "none" and controller is None:
        raise AnalysisError(f"{where}: controller: !NoController has no closed loop to analyse")
    if int(frequency_points) < 100:
        raise ValueError(f"frequency_points: {frequency_points!r} must be >= 100")
    spec = resolve_robot(s)
    notes = ["the controller is fed the true state: estimators, the wheel-speed observer, "
             "sensor noise, encoder quantization and saturations are not part of this "
             "linear analysis"]
    pivot, equilibrium = _linear_pivot(s, where, notes)

    # The controller, built exactly as the simulation builds it.
    s_ctrl = copy.deepcopy(s)
    if getattr(s_ctrl.controller, "yaw_amplitude_deg", 0.0) != 0.0:
        s_ctrl.controller.yaw_amplitude_deg = 0.0
        notes.append("yaw reference: the sinusoidal yaw reference is an exogenous input; "
                     "the loop is analysed about the regulation point (reference held at "
                     "its initial value)")
    if controller is None:
        _, ccube = build_cube_diagram(spec, copy.deepcopy(s.plant))
        controller = scenario_controller(s_ctrl, ccube, gated=False)
    # The plant: the scenario's perturbation (builder.plant_robot), the controller nominal.
    nominal_spec, spec = spec, plant_robot(s, spec)
    if spec is not nominal_spec:
        notes.append("perturbed plant (perturbation): the plant is linearized at its own "
                     "equilibrium, the nominal controller at the nominal one (its Jacobian)")
    period = float(getattr(controller, "period"))
    if not (math.isfinite(period) and period > 0):
        raise AnalysisError(f"{where}: controller.period: {period!r} must be > 0")

    # The plant.
    if s.plant.gravity != GRAVITY:
        notes.append(f"plant.gravity {s.plant.gravity} differs from the linear model's {GRAVITY}")
    lin = linearize(spec, pivot, equilibrium, time_step=0.0, joint_damping=s.plant.joint_damping)
    _, mcube = build_cube_diagram(spec, PlantConfig.of(pivot, time_step=0.0,
                                                       joint_damping=s.plant.joint_damping))
    n = lin.state_dim
    if state_names(mcube) != lin.state_names:
        raise AnalysisError(f"{where}: the plant's state order differs from the linearization's")
    nq = mcube.plant.num_positions()
    nw = len(mcube.wheel_joints)
    if nw == 0:
        raise AnalysisError(f"{where}: plant.weld_wheels: the plant has no wheels to control")
    S = np.zeros((nw, n))
    for i, j in enumerate(mcube.wheel_joints):
        S[i, nq + j.velocity_start()] = 1.0

    # The motor, its linear map at zero command and zero speed.
    compensates = bool(getattr(controller, "friction_compensation", False)) and \
        spec.wheel_friction.coulomb > 0
    if compensates and coulomb == "band":
        raise AnalysisError(
            f"{where}: coulomb 'band': the controller's sign(w) Coulomb compensation has no "
            "linearization at w = 0; use coulomb='turning'")
    P, Dc, Dw, motor_info = _motor_map(s, spec, pivot, mcube, coulomb, notes)
    A = lin.A + lin.B @ P @ Dw @ S
    B = lin.B @ P @ Dc

    # The controller's tick map, at the equilibrium it was designed for.
    if spec is nominal_spec:
        tick = _TickMap(controller, mcube, lin.x0, where)
    else:
        _, ncube = build_cube_diagram(nominal_spec, PlantConfig.of(pivot, time_step=0.0,
                                                                   joint_damping=s.plant.joint_damping))
        x_nom = linearize(nominal_spec, pivot, equilibrium, time_step=0.0,
                          joint_damping=s.plant.joint_damping).x0
        tick = _TickMap(controller, ncube, x_nom, where)
    Du, Dz, Fx, Fz = tick.jacobians()
    nz = Dz.shape[1]
    nu = Du.shape[0]
    if nu != nw:
        raise AnalysisError(f"{where}: the controller outputs {nu} torques for {nw} wheels")

    # Continuous loop.
    T = period
    A_open_c = np.zeros((n + nz, n + nz))
    A_open_c[:n, :n] = A
    A_open_c[n:, :n] = Fx / T
    A_open_c[n:, n:] = (Fz - np.eye(nz)) / T
    B_c = np.vstack([B, np.zeros((nz, nu))])
    C_c = np.hstack([Du, Dz])
    A_cl = A_open_c + B_c @ C_c

    # Sampled-data loop.
    h = s.plant.time_step
    if delay is None:
        # The simulation's timing (module docstring): a discrete plant with sampled output
        # ports steps before the tick reads it (no delay); without, at the same time (h).
        d = h if (h > 0 and not s.plant.multibody.use_sampled_output_ports) else 0.0
    else:
        d = float(delay)
    extra = actuation_delay_steps(s) if delay is None else 0
    if extra:  # the perturbation's delay line (builder), in plant steps
        d += extra * h
        notes.append(f"actuation delay (perturbation): {extra * h * 1e3:g} ms more")
    if not (math.isfinite(d) and 0.0 <= d < T):
        raise AnalysisError(f"{where}: delay {d!r} s must be in [0, period {T}) "
                            "(plant.time_step must be smaller than controller.period)")
    if h > 0 and abs(T / h - round(T / h)) > 1e-9:
        notes.append(f"controller.period {T} is not a multiple of plant.time_step {h}: the "
                     "simulated timing varies from tick to tick, which this model ignores")
    if discretization == "zoh":
        Phi2, G0 = zoh(A, B, T - d)
        if d > 0:
            Phi1, Gd = zoh(A, B, d)
            Phi, G1 = Phi2 @ Phi1, Phi2 @ Gd
        else:
            Phi, G1 = Phi2, np.zeros((n, nu))
    else:
        Phi, G1, G0 = _drake_steps(spec, pivot, equilibrium, s, lin, P, Dc, Dw, S, T, d, where)
    nh = nu if d > 0 else 0
    N = n + nz + nh
    Phi_open = np.zeros((N, N))
    Phi_open[:n, :n] = Phi
    Phi_open[n:n + nz, :n] = Fx
    Phi_open[n:n + nz, n:n + nz] = Fz
    Gam = np.zeros((N, nu))
    Gam[:n] = G0
    if nh:
        Phi_open[:n, n + nz:] = G1
        Gam[n + nz:] = np.eye(nu)
    C_d = np.zeros((nu, N))
    C_d[:, :n + nz] = C_c
    Phi_cl = Phi_open + Gam @ C_d

    names = lin.state_names
    internal = tick.internal_names
    held = [f"held_torque_{c}" for c in tick.channel_names] if nh else []
    stable_c, marg_c, _ = _verdict(A_cl, B_c, C_c, names + internal, "continuous", T)
    stable_d, marg_d, bad_d = _verdict(Phi_cl, Gam, C_d, names + internal + held, "discrete", T)

    margins_d = [_loop_margins(Phi_cl, Gam, C_d, i, tick.channel_names[i], "discrete", T,
                               frequency_points, stable_d) for i in range(nu)]
    margins_c = [_loop_margins(A_cl, B_c, C_c, i, tick.channel_names[i], "continuous", T,
                               frequency_points, stable_c) for i in range(nu)]
    if not stable_d:
        notes.append("the sampled-data loop is unstable: its margins are not defined (None); "
                     "the crossover frequencies are still listed")
    if h > 0 and s.plant.multibody.use_sampled_output_ports and delay is None:
        notes.append(f"sampled-data loop: the discrete plant's step at a tick runs before the "
                     f"tick, which reads the state {h * 1e3:g} ms later and whose torque acts "
                     f"from then on for one period of {T * 1e3:g} ms: no delay after the sample")
    else:
        notes.append(f"sampled-data loop: the torque computed at a tick acts {d * 1e3:g} ms "
                     f"after its sample, held for one period of {T * 1e3:g} ms")
    return ClosedLoopResult(
        scenario=s.name, robot=spec.name, pivot=pivot, equilibrium=equilibrium,
        controller_type=s.controller.kind, period=T, delay=d,
        plant_state_names=list(names), internal_state_names=internal,
        channel_names=tick.channel_names, A=A, B=B, Du=Du, Dz=Dz, Fx=Fx, Fz=Fz,
        A_closed=A_cl, Phi_closed=Phi_cl, Phi_open=Phi_open, Gamma_open=Gam, C_open=C_d,
        eigenvalues=_sorted(np.linalg.eigvals(A_cl)),
        discrete_eigenvalues=_sorted(np.linalg.eigvals(Phi_cl)),
        stable=stable_d, stable_continuous=stable_c,
        marginal_modes=marg_c, discrete_marginal_modes=marg_d, unstable_modes=bad_d,
        margins=margins_d, continuous_margins=margins_c, motor=motor_info,
        note="; ".join(notes) + ".", controller=controller,
    )


def _drake_steps(spec, pivot, equilibrium, s, lin, P, Dc, Dw, S, T, d, where):
    """(Phi, G1, G0) of one period from Drake's discrete plant step (module docstring)."""
    h = s.plant.time_step
    if not h > 0:
        raise AnalysisError(f"{where}: discretization 'drake' needs a discrete plant "
                            f"(plant.time_step > 0), got {h!r}")
    m = T / h
    nd = d / h
    if abs(m - round(m)) > 1e-9 or abs(nd - round(nd)) > 1e-9:
        raise AnalysisError(f"{where}: discretization 'drake': controller.period {T} and the "
                            f"delay {d} must be multiples of plant.time_step {h}")
    m, nd = int(round(m)), int(round(nd))
    disc = linearize(spec, pivot, equilibrium, time_step=h, joint_damping=s.plant.joint_damping)
    if disc.state_names != lin.state_names:
        raise AnalysisError(f"{where}: the discrete plant's states {disc.state_names} differ "
                            f"from the continuous plant's {lin.state_names}")
    # The motor reads the wheel speed at the start of each plant step (explicit).
    Ah = disc.A + disc.B @ P @ Dw @ S
    Bh = disc.B @ P @ Dc
    Phi = np.linalg.matrix_power(Ah, m)
    G1 = np.zeros_like(Bh)
    G0 = np.zeros_like(Bh)
    for j in range(m):  # step j of the period, j = 0 first
        Aj = np.linalg.matrix_power(Ah, m - 1 - j)
        if j < nd:
            G1 += Aj @ Bh
        else:
            G0 += Aj @ Bh
    return Phi, G1, G0


def _linear_pivot(s: Scenario, where: str, notes: List[str]):
    """The pivot and equilibrium of the linear model."""
    pivot = s.plant.pivot
    jumping = s.jump is not None
    # Where a jump ends (as the scoring does): upright on the hinge, on the edge on the
    # ground.
    eq = s.target_equilibrium()
    if s.corner is not None:  # the whole chain: the scenario's controller is its edge LQR
        eq = "edge"
        notes.append("face-to-corner chain: the scenario's (edge) controller is analysed on the "
                     "edge; the corner stage's LQR is the design of cubli_eth_corner_lqr")
    if jumping:
        notes.append(f"jump scenario: the balance controller is analysed at the {eq} "
                     "equilibrium it catches the robot at (the supervisor passes its torque "
                     "through in balance mode, the brake released)")
    if pivot == "free":
        rigid = {"edge": ("hinge", "upright"), "corner": ("ball", "corner")}
        if eq not in rigid:
            raise AnalysisError(
                f"{where}: initial.equilibrium: {eq!r} on the free pivot has no balance loop "
                "to analyse (use edge or corner)")
        notes.append(f"free pivot: analysed on the equivalent rigid pivot ({rigid[eq][0]}, "
                     "a sticking contact): the contact's compliance and sliding are not modelled")
        return rigid[eq]
    if pivot == "hinge" and eq == "lying":
        raise AnalysisError(
            f"{where}: initial.equilibrium: 'lying' rests on the floor (a joint limit); "
            "there is no balance loop to analyse there (use upright)")
    return pivot, eq


def _motor_map(s: Scenario, spec, pivot: str, mcube, coulomb: str, notes: List[str]):
    """(P, Dc, Dw, info): plant actuation = P (Dc command + Dw wheel speed), the motor
    model differentiated by Drake's AutoDiffXd at zero command and zero wheel speed."""
    nw = len(mcube.wheel_joints)
    nu = mcube.plant.num_actuators()
    if not s.motor:
        notes.append("motor: false, the command drives the plant's actuation directly")
        return np.eye(nu, nw), np.eye(nw), np.zeros((nw, nw)), {"model": "none"}
    from ..station.drive import actuation_map, motor_diagram, motor_law

    b = DiagramBuilder()
    cube = add_cube_plant(b, spec, PlantConfig.of(pivot, time_step=0.0,
                                                 joint_damping=s.plant.joint_damping))
    law = motor_law(cube)
    if law.has_current_state:
        raise AnalysisError(f"robot {spec.name!r}: a motor model with internal states "
                            "(inductance) is not supported by the closed-loop analysis")
    ad = motor_diagram(law, nw).ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    seed = InitializeAutoDiff(np.zeros(2 * nw)).reshape(-1)
    ad.GetInputPort("command").FixValue(ctx, seed[:nw])
    ad.GetInputPort("wheel_speed").FixValue(ctx, seed[nw:])
    J = ExtractGradient(ad.GetOutputPort("torque").Eval(ctx))
    Dc, Dw = J[:, :nw], J[:, nw:]
    info = {"model": law.model, "driver": law.driver,
            "torque_per_command": np.diag(Dc).tolist(),
            "torque_per_wheel_speed": np.diag(Dw).tolist()}
    fm = law.friction
    if fm.coulomb > 0:
        slope = fm.coulomb / fm.speed_band
        info["coulomb_band_slope"] = slope
        info["coulomb"] = coulomb
        if coulomb == "turning":
            Dw = Dw + slope * np.eye(nw)
            info["torque_per_wheel_speed"] = np.diag(Dw).tolist()
            notes.append(
                f"Coulomb friction ({fm.coulomb:g} N m): linearized for a turning wheel, as a "
                f"constant torque (zero slope), and so is a controller's sign(w) compensation; "
                f"inside the +-{fm.speed_band:g} rad/s smoothing band the simulated friction "
                f"acts as damping {slope:.4g} N m s/rad instead (coulomb='band')")
        else:
            notes.append(
                f"Coulomb friction: the smoothed tanh(w / {fm.speed_band:g}) {fm.coulomb:g} N m "
                f"linearized at w = 0, damping {slope:.4g} N m s/rad (valid inside the band only)")
    return actuation_map(cube), Dc, Dw, info


# --------------------------------------------------------------- controller linearization


class _TickMap:
    """One controller tick as a function (plant state deviation, internal state) ->
    (torque, next internal state), around the latched state at the equilibrium, fed by
    the true-state law on the analysis plant."""

    def __init__(self, law, mcube, x0: np.ndarray, where: str):
        self.law = law
        self.where = where
        self.x0 = np.asarray(x0, float)
        self.truth = TrueState.of(mcube, period=law.period)
        self.channel_names = [j.name() for j in mcube.wheel_joints]
        needed = {"quaternion", "angular_velocity", "wheel_angle", "wheel_speed"}
        have = {p.name for p in law.inputs}
        if not needed <= have:
            raise AnalysisError(f"{where}: the controller has no inputs {sorted(needed - have)}")
        self.t = max(0.0, float(getattr(law, "start", 0.0)))  # ticks before it do nothing
        self.internal = list(law.internal_states())
        names = law.state_names()
        self.internal_names = [names[i] for i in self.internal]
        self.n_torque = law.outputs[law.output_index("torque")].size
        # The latch: tick twice at the equilibrium and keep the result.
        z = law.initial_state()
        for _ in range(2):
            z = law.update(z, self._inputs(self.x0), self.t)
        self.z0 = np.asarray(z, float)
        u0 = self.z0[:self.n_torque]
        limit = float(getattr(law, "torque_limit", 1.0))
        scale = limit if math.isfinite(limit) else 1.0
        if not np.all(np.abs(u0) <= 1e-9 * max(scale, 1.0)):
            raise AnalysisError(
                f"{where}: the controller commands {u0.tolist()} N m at the equilibrium; the "
                "closed loop has no equilibrium there (check controller references, e.g. "
                "gains.theta_ref)")
        if "fallen" in [p.name for p in law.outputs]:
            fallen = law.output(self.z0, {}, self.t)[law.output_index("fallen")]
            if scalar.value(fallen[0]) > 0.5:
                raise AnalysisError(f"{where}: the controller reports 'fallen' at the equilibrium")

    def _inputs(self, x):
        q, w, wa, ws = self.truth.output(None, {"plant_state": x}, self.t)
        u = {"quaternion": q, "angular_velocity": w, "wheel_angle": wa, "wheel_speed": ws}
        if any(p.name == "enable" for p in self.law.inputs):
            u["enable"] = np.ones(1)
        return u

    def jacobians(self):
        """(Du, Dz, Fx, Fz): torque = Du x + Dz z, z[k+1] = Fx x + Fz z, by AutoDiffXd."""
        n, nz = len(self.x0), len(self.internal)
        v = InitializeAutoDiff(np.concatenate([self.x0, self.z0[self.internal]])).reshape(-1)
        x = v[:n]
        z = np.array([AutoDiffXd(float(c)) for c in self.z0], dtype=object)
        for k, i in enumerate(self.internal):
            z[i] = v[n + k]
        nxt = self.law.update(z, self._inputs(x), self.t)
        torque = np.array([c if isinstance(c, AutoDiffXd) else AutoDiffXd(float(c))
                           for c in nxt[:self.n_torque]], dtype=object)
        J_u = _gradient(torque, n + nz)
        J_z = _gradient(nxt[self.internal], n + nz) if nz else np.zeros((0, n))
        return J_u[:, :n], J_u[:, n:], J_z[:, :n], J_z[:, n:]


def _gradient(values, size: int) -> np.ndarray:
    """The rows d value / d variables of AutoDiffXd (or float: zero) values."""
    rows = []
    for c in values:
        if isinstance(c, AutoDiffXd) and c.derivatives().size:
            d = np.zeros(size)
            d[:c.derivatives().size] = c.derivatives()
            rows.append(d)
        else:
            rows.append(np.zeros(size))
    return np.array(rows).reshape(len(rows), size)


# ------------------------------------------------------------------------- the verdict


def decompose(M: np.ndarray, Bu: np.ndarray, Cu: np.ndarray,
              rtol: float = DECOMPOSITION_RTOL) -> Decomposition:
    """Kalman decomposition of M with respect to the input Bu and the output Cu."""
    n = M.shape[0]
    Vc = controllable_basis(M, Bu, rtol)
    if Vc.shape[1] < n:
        perp = scipy.linalg.null_space(Vc.T)
        Au = perp.T @ M @ perp
        unc, W = np.linalg.eig(Au.T)
        unc_left = perp @ W
    else:
        unc, unc_left = np.zeros(0, complex), np.zeros((n, 0))
    Mc = Vc.T @ M @ Vc
    Kc = Cu @ Vc
    Vo = controllable_basis(Mc.T, Kc.T, rtol)
    if Vo.shape[1] < Mc.shape[0]:
        Nn = scipy.linalg.null_space(Vo.T)
        unobs, V = np.linalg.eig(Nn.T @ Mc @ Nn)
        unobs_right = Vc @ Nn @ V
    else:
        unobs, unobs_right = np.zeros(0, complex), np.zeros((n, 0))
    minimal = np.linalg.eigvals(Vo.T @ Mc @ Vo) if Vo.shape[1] else np.zeros(0, complex)
    return Decomposition(minimal, unc, unobs, unc_left, unobs_right)


def _at_origin(ev, kind: str, T: float):
    ev = np.asarray(ev, complex)
    return np.abs(ev - 1.0) <= ZERO_TOL * T if kind == "discrete" else np.abs(ev) <= ZERO_TOL


def _strictly_stable(ev, kind: str, T: float):
    ev = np.asarray(ev, complex)
    return np.abs(ev) < 1.0 - ZERO_TOL * T if kind == "discrete" else ev.real < -ZERO_TOL


def _mode_entry(ev: complex, vec: np.ndarray, kind_mode: str, names: List[str],
                kind: str, T: float) -> dict:
    vec = np.asarray(vec, complex)
    vec = vec / vec[np.argmax(np.abs(vec))]
    s = np.log(ev) / T if kind == "discrete" else ev
    big = np.argsort(-np.abs(vec))[:4]
    entry = {"kind": kind_mode, "meaning": MEANINGS[kind_mode],
             "eigenvalue": [float(s.real), float(s.imag)],
             "dominant_states": [names[i] for i in big if abs(vec[i]) > 1e-3]}
    if kind == "discrete":
        entry["z"] = [float(ev.real), float(ev.imag)]
    key = "left_vector" if kind_mode == "conserved" else "right_vector"
    entry[key] = [float(v.real) for v in vec]
    return entry


def _verdict(M, Bu, Cu, names, kind: str, T: float):
    """(stable, marginal modes, unstable eigenvalues) of a closed loop; module docstring.

    A conserved quantity and its integral form a Jordan block at the origin, whose computed
    eigenvalues split by ~sqrt(round-off) (1e-7 .. 1e-6 1/s here): the modes of a
    non-minimal block within CLUSTER_TOL of the origin are taken together, and are at the
    origin when their mean (which round-off moves only by ~1e-16 |M|) is within ZERO_TOL.
    """
    dec = decompose(M, Bu, Cu)
    bad = list(dec.minimal[~_strictly_stable(dec.minimal, kind, T)])
    marginal = []
    for evs, vecs, mode in ((dec.uncontrollable, dec.unc_left, "conserved"),
                            (dec.unobservable, dec.unobs_right, "ignored_integrator")):
        evs = np.asarray(evs, complex)
        s_units = (evs - 1.0) / T if kind == "discrete" else evs
        near = np.abs(s_units) <= CLUSTER_TOL
        at_origin = bool(np.any(near)) and abs(np.mean(s_units[near])) <= ZERO_TOL
        for k, ev in enumerate(evs):
            if near[k] and at_origin:
                marginal.append(_mode_entry(complex(ev), vecs[:, k], mode, names, kind, T))
            elif not _strictly_stable(ev, kind, T):
                bad.append(ev)
    return len(bad) == 0, marginal, [complex(e) for e in bad]


# --------------------------------------------------------------------------- margins


def _minimal(A, b, c, rtol=DECOMPOSITION_RTOL):
    """A minimal realization (A_m, b_m, c_m) of c (sI - A)^-1 b."""
    V = controllable_basis(A, b[:, None], rtol)
    A1, b1, c1 = V.T @ A @ V, V.T @ b, c @ V
    W = controllable_basis(A1.T, c1[:, None], rtol)
    return W.T @ A1 @ W, W.T @ b1, c1 @ W


def _frequency_response(Am, bm, cm, points: np.ndarray) -> np.ndarray:
    """c (pI - A)^-1 b at the complex points p."""
    n = Am.shape[0]
    if n == 0:
        return np.zeros(len(points), complex)
    lam, V = np.linalg.eig(Am)
    if np.linalg.cond(V) < 1e8:
        left = cm @ V
        right = np.linalg.solve(V, bm)
        return (left * right) @ (1.0 / (points[None, :] - lam[:, None]))
    M = points[:, None, None] * np.eye(n)[None] - Am[None]
    return np.einsum("j,kj->k", cm, np.linalg.solve(M, np.broadcast_to(bm, (len(points), n))[..., None])[..., 0])


def _loop_margins(M_cl, Bu, Cu, i: int, name: str, kind: str, T: float,
                  points: int, nominal_stable: bool = True) -> LoopMargins:
    """Margins of the loop broken at channel i; see the module docstring."""
    b, c = Bu[:, i], Cu[i, :]
    A_br = M_cl - np.outer(b, c)
    Am, bm, cm = _minimal(A_br, b, c)
    discrete = kind == "discrete"

    def stable_at(k):
        ev = np.linalg.eigvals(Am + k * np.outer(bm, cm)) if Am.shape[0] else np.zeros(0)
        return bool(np.all(_strictly_stable(ev, kind, T)))

    def to_point(w):
        w = np.asarray(w, float)
        return np.exp(1j * w * T) if discrete else 1j * w

    def L(w):
        return -_frequency_response(Am, bm, cm, np.atleast_1d(to_point(w)))

    ol = np.linalg.eigvals(Am) if Am.shape[0] else np.zeros(0)
    unstable_ol = int(np.sum(~_strictly_stable(ol, kind, T)))
    w_max = math.pi / T if discrete else 1e4
    grid = np.logspace(-4, math.log10(w_max), int(points))
    grid[-1] = w_max
    pole_at_zero = bool(np.any(_at_origin(ol, kind, T)))
    if not pole_at_zero:
        grid = np.concatenate([[0.0], grid])
    Lg = L(grid)

    # Phase crossovers: L real and negative.  L of a real system is real at w = 0 (unless
    # it has a pole there) and, sampled, at the Nyquist frequency (z = -1): always
    # candidates; in between, the sign changes of Im L.
    pc_w = [] if pole_at_zero else [0.0]
    if discrete:
        pc_w.append(w_max)
    first = 0 if pole_at_zero else 1
    im = Lg.imag
    last = len(grid) - 2 if discrete else len(grid) - 1  # intervals not touching z = -1
    for k in range(first, last):
        if im[k] * im[k + 1] < 0:
            pc_w.append(scipy.optimize.brentq(
                lambda x: float(L(x).imag[0]), grid[k], grid[k + 1], xtol=1e-14, rtol=1e-13))
    pc_w = sorted(set(pc_w))
    pc_L = [complex(L(w)[0].real) for w in pc_w]
    keep = [(w, Lw) for w, Lw in zip(pc_w, pc_L) if Lw.real < 0]
    pc_w = [w for w, _ in keep]
    pc_k = [-1.0 / Lw.real for _, Lw in keep]
    above = [k for k in pc_k if k > 1.0]
    below = [k for k in pc_k if k < 1.0]
    k_up = min(above) if above else None
    k_lo = max(below) if below else None

    # Gain crossovers: |L| = 1.
    mag = np.log(np.abs(Lg) + 1e-300)
    gc_w = []
    for k in range(len(grid) - 1):
        if mag[k] == 0.0 or mag[k] * mag[k + 1] < 0:
            w = grid[k] if mag[k] == 0.0 else scipy.optimize.brentq(
                lambda x: float(np.log(np.abs(L(x)[0]))), grid[k], grid[k + 1], xtol=1e-14, rtol=1e-13)
            gc_w.append(w)
    pms, delays = [], []
    for w in gc_w:
        phase = math.degrees(np.angle(L(w)[0]))
        pm = (phase + 180.0 + 180.0) % 360.0 - 180.0
        if pm == -180.0:
            pm = 180.0
        pms.append(pm)
        if w > 0:
            delays.append(math.radians(pm % 360.0) / w)
    pm = min(pms, key=abs) if pms else None
    verified = True
    if not nominal_stable:  # margins measure the distance to instability of a stable loop
        k_up = k_lo = pm = None
        delays = []
        verified = False
    if k_up is not None:
        verified &= stable_at(0.995 * k_up) and not stable_at(1.005 * k_up)
    if k_lo is not None:
        verified &= stable_at(1.005 * k_lo) and not stable_at(0.995 * k_lo)
    return LoopMargins(
        channel=i, name=name,
        gain_margin_db=20 * math.log10(k_up) if k_up else None,
        gain_reduction_margin_db=20 * math.log10(k_lo) if k_lo else None,
        phase_margin_deg=pm, delay_margin_s=min(delays) if delays else None,
        phase_crossovers_rad_s=pc_w, phase_crossover_gains=pc_k,
        gain_crossovers_rad_s=gc_w, gain_crossover_phase_margins_deg=pms,
        open_loop_unstable_poles=unstable_ol, verified=bool(verified), k_upper=k_up, k_lower=k_lo,
        nominal_stable=bool(nominal_stable))


def shipped_controller_scenarios() -> List[Path]:
    """The shipped scenario files (diagrams/*.yaml) that have a controller."""
    from ..scenario.schema import diagrams_dir

    out = []
    for p in sorted(diagrams_dir().glob("*.yaml")):
        if load_scenario(p).controller.kind != "none":
            out.append(p)
    return out
