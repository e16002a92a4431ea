"""The simulated experiment (paper 001 section IV, Fig. 7): the scenario's edge closed
loop with the multisine added to the controller's current command at the motor input,
logged at the controller rate and aligned sample by sample.

Every run goes through the one builder (``cubli_drake.scenario.builder.build``): a copy of
the scenario gets ``excitation`` (``Excitation``: the ``TableExcitation`` law after the
controller), the controller period as its log period and the realization's length as its
duration.
"""

import copy
import math
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from ...laws.encoder import coarse_wheel_speed
from ...laws.imu import mpu6050_gyro
from ...model.robot import RobotSpec
from ...model.rotations import hinge_angle_and_rate, unit_quaternion
from ...scenario.builder import build, resolve_robot
from ...scenario.schema import Excitation, Scenario
from .errors import SysidError
from .model import OUTPUTS, edge_geometry
from .multisine import Multisine

# s from the release (controller start, DC line on) to the sines: with the transient
# period, 13 s = 7 time constants of the loop's slowest pole (0.53 rad/s) for the wheel's
# spin-up to its DC speed.
DEFAULT_SETTLE_S = 3.0
# What a realization logs (cubli_drake.scenario.builder's log names).
LOGS = ("excitation", "motor_current", "controller_quaternion", "controller_angular_velocity",
        "measured_wheel_speed", "plant_state", "fallen")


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


def measurement_noise_std(spec: RobotSpec, rate: Optional[float] = None) -> Dict[str, float]:
    """Per-sample noise of the measured outputs with the shipped sensor models: the mean of
    the IMUs' MPU-6050 gyros (white noise density / sqrt(T), quantization LSB / sqrt(12),
    averaged over the IMUs; ``cubli_drake.laws.imu``), the driver's wheel speed (spec
    encoder.speed_noise) and the tilt (the gyro's, integrated over a sample: small).  Used
    with ``estimator: !TrueState`` and ``sensors.noise``, added to the true logged outputs."""
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"measurement_noise_std: spec must be a RobotSpec (load_robot), got {spec!r}")
    n_imu = max(1, len(spec.imus))
    g = mpu6050_gyro()
    rate = rate or (spec.imus[0].rate if spec.imus else 200.0)
    gyro = math.sqrt((g.noise_density * math.sqrt(rate)) ** 2 + g.lsb ** 2 / 12) / math.sqrt(n_imu)
    return {"theta": math.radians(0.05), "theta_dot": gyro, "wheel_speed": float(spec.encoder.speed_noise)}


def check_scenario(s: Scenario) -> None:
    """Raise SysidError unless ``s`` is the plain edge closed loop: hinge, upright, the
    edge LQR, the motor model, no jump, catch, brake test or disturbances."""
    where = s.source or s.name or "scenario"
    if s.plant.pivot != "hinge" or s.initial.equilibrium not in ("upright", "edge"):
        raise SysidError(f"{where}: sysid balances on the edge: plant.pivot must be hinge and "
                         f"initial.equilibrium upright (got {s.plant.pivot!r}, {s.initial.equilibrium!r})")
    if s.controller.kind != "lqr":
        raise SysidError(f"{where}: sysid needs the nominal edge controller: controller !Lqr "
                         f"(got {s.controller.kind!r})")
    if not s.motor:
        raise SysidError(f"{where}: sysid needs the motor model (motor: true): u is its current")
    if s.jump is not None or s.catch is not None or s.brake_test is not None or s.disturbances:
        raise SysidError(f"{where}: sysid runs the plain closed loop: no jump, catch, brake_test "
                         "or disturbances")


def simulate_realization(scenario: Scenario, multisine: Multisine, periods: int, seed: int = 0,
                         settle: float = DEFAULT_SETTLE_S, skip_periods: int = 0) -> SysidRun:
    """Simulate the closed loop with ``periods`` periods of ``multisine`` after start-up.

    The multisine's sines start ``settle`` seconds after the controller (scenario
    ``controller.start``) and the hand's release (``initial.hold_until``), rounded to a
    controller tick, its DC part already at the release; the returned logs start with
    the sines.  ``seed``: the diagram's random seed (the sensor noise).  ``skip_periods``:
    how many of them are transient (left out of the reported maximum tilt).  The
    scenario's own ``excitation``, ``duration``, ``log_period`` and ``random_seed`` are
    replaced (on a copy).
    """
    check_scenario(scenario)
    s = copy.deepcopy(scenario)
    T = s.controller.period
    if abs(multisine.sample_time - T) > 1e-12:
        raise SysidError(f"multisine sample time {multisine.sample_time} != controller period {T}")
    spec = resolve_robot(s)
    true_state = s.estimator.kind == "true_state"
    if not true_state and coarse_wheel_speed(spec.encoder):
        raise SysidError(f"robot {spec.name!r}: Hall-only wheel speeds need the wheel speed "
                         "observer; sysid supports the driver's speed (encoder.velocity: driver)")
    geo = edge_geometry(spec, s.plant.gravity)
    w = geo.wheel_index
    t_on = math.ceil(max(s.controller.start, s.initial.hold_until) / T - 1e-9) * T
    t0 = math.ceil((t_on + settle) / T - 1e-9) * T
    n = periods * multisine.samples_per_period
    t_end = t0 + (n + 1) * T
    s.excitation = Excitation(samples=list(multisine.signal(1) - multisine.dc), dc=multisine.dc,
                              start=t0, dc_start=t_on, wheel=w, gain=float(spec.motor.torque_constant))
    s.duration = t_end
    s.log_period = T
    s.random_seed = int(seed)
    sd = build(s, logs=LOGS)
    if sd.logs is None or "motor_current" not in sd.logs:
        raise SysidError(f"robot {spec.name!r}: the motor model has no current output (K_t unknown)")
    simulator = sd.simulator()
    simulator.AdvanceTo(t_end)
    ctx = simulator.get_context()
    times, data = sd.logs.read(ctx)
    # The loggers publish before the tick's updates: the sample at (k + 1) T holds the
    # command applied over [k T, (k + 1) T) and the sensors' samples taken at k T.
    # Sampled sensors (IMUs, encoders) and the estimator hold their tick-k T samples at
    # (k + 1) T too; signals computed from the plant's state (the true state) are the
    # state at the logging instant, so they are taken one sample earlier to match.
    k_start = int(np.searchsorted(times, t0 + T - 1e-9))
    sl = slice(k_start, k_start + n)
    sl_state = slice(k_start - 1, k_start - 1 + n)
    sl_sensor = sl if not true_state else sl_state
    cube = sd.cube
    R_BM = cube.X_BM.rotation().matrix()
    quat = data["controller_quaternion"][:, sl_sensor]
    theta = np.array([hinge_angle_and_rate(unit_quaternion(q), np.zeros(3), R_BM)[0] for q in quat.T])
    rate = (R_BM.T @ data["controller_angular_velocity"][:, sl_sensor])[0]
    wheel = data["measured_wheel_speed"][w, sl_sensor]
    x = data["plant_state"]
    nq = cube.plant.num_positions()
    th_true = x[cube.pivot_joint.position_start(), sl_state]
    rate_true = x[nq + cube.pivot_joint.velocity_start(), sl_state]
    wheel_true = x[nq + cube.wheel_joints[w].velocity_start(), sl_state]
    y = np.vstack([theta, rate, wheel])
    y_true = np.vstack([th_true, rate_true, wheel_true])
    if true_state and s.sensors.noise:
        std = measurement_noise_std(spec)
        rng = np.random.default_rng(int(seed) + 7919)
        y = y + np.array([[std[o]] for o in OUTPUTS]) * rng.standard_normal(y.shape)
    cur = data["motor_current"][w]
    return SysidRun(r=data["excitation"][0, sl], u=cur[sl], y=y, y_true=y_true, times=times[sl],
                    fallen=bool(data["fallen"][0, -1] > 0.5),
                    max_abs_current=float(np.max(np.abs(cur[k_start:]))),
                    max_tilt=float(np.max(np.abs(th_true[skip_periods * multisine.samples_per_period:]))),
                    simulated_s=float(t_end))


def realization_job(job: tuple) -> SysidRun:
    """``simulate_realization(*job)``: the picklable job ``run_sysid`` hands to
    ``run_parallel`` (a Scenario pickles as its YAML)."""
    return simulate_realization(*job)
