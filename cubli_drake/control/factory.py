"""Scenario kinds -> laws: the controllers designed from the plant, the estimators fed as
their papers feed them.

- ``make_controller(config, cube)``: the controller law of a ``cubli_drake.control.config``
  kind (None for ``NoController``).
- ``add_estimator(wiring, config, station, ...)``: the estimator's laws on a wiring:
  ``ahrs`` (paper 000) on the first IMU, accelerometer through the first-order 25 Hz
  low-pass, gyro through the second-order 40 Hz Butterworth (eq. 21); ``complementary``
  (paper 003) on the first IMU, raw; ``multi_accelerometer`` (paper 001) on every IMU of
  the spec (ETH: six), raw; ``true_state`` on the plant state.
"""

import dataclasses
import math
from typing import Optional, Tuple

from ..laws.base import LawError
from ..laws.controller import ControllerLaw
from ..laws.corner import EulerPd as EulerPdLaw
from ..laws.corner import FeedbackLinearization as FeedbackLinearizationLaw
from ..laws.corner import SinusoidalYaw, corner_quaternion
from ..laws.estimators import Ahrs as AhrsLaw
from ..laws.estimators import ComplementaryFilter as ComplementaryLaw
from ..laws.estimators import MultiAccelerometerTilt
from ..laws.estimators import TrueState as TrueStateLaw
from ..laws.filters import butterworth, lowpass_first_order
from ..laws.lqr import Lqr as LqrLaw
from ..laws.pid import ParallelPid
from ..model.plant import CubePlant, edge_axle_frame
from ..model.reduced import CubeModel
from . import config as cfg
from .feedback_linearization import design_gains
from .lqr import design_lqr

BALANCE_DESIGN = {"edge": ("hinge", "upright"), "corner": ("ball", "corner")}


def torque_limit(c: cfg.ControllerCommon, spec) -> float:
    """The controller's clip [N m]: its own, else the robot's (``spec``) motor limit, else
    none."""
    return c.torque_limit or spec.motor.torque_limit or math.inf


def make_controller(c, cube: CubePlant, *, gated: bool = False, wheel: int = 0,
                    name: Optional[str] = None, tunable: bool = False) -> Optional[ControllerLaw]:
    """The controller law of kind ``c`` for ``cube``'s robot.  ``gated``: with an
    ``enable`` input (a supervisor's hand-over); ``wheel``: the wheel the edge PID drives;
    ``tunable``: its gains from a ``gains`` input (``ControllerLaw``)."""
    if isinstance(c, cfg.NoController):
        return None
    spec = cube.robot
    common = dict(period=c.period, torque_limit=torque_limit(c, spec),
                  fall_limit=math.radians(c.fall_limit_deg), start=c.start, gated=gated,
                  fault_after=c.fault_after, tunable=tunable)
    name = name or f"controller_{c.kind}"
    if isinstance(c, cfg.Pid):
        if cube.config.pivot == "ball":
            raise LawError("controller: !Pid balances on an edge: use the hinge or free pivot")
        R_BM = edge_axle_frame(spec).rotation().matrix()
        return ParallelPid(spec.num_wheels, R_BM, c.gains, wheel=wheel, name=name, **common)
    if isinstance(c, cfg.Lqr):
        if c.balance not in BALANCE_DESIGN:
            raise LawError(f"controller.balance: {c.balance!r} is not one of {', '.join(BALANCE_DESIGN)}")
        pivot, eq = BALANCE_DESIGN[c.balance]
        design = design_lqr(spec, pivot, eq, period=0.0 if c.continuous else c.period,
                            weights=c.weights, integrator=c.integrator)
        if c.gain_scale != 1.0:
            design = dataclasses.replace(design, K=c.gain_scale * design.K)
        R_BM = edge_axle_frame(spec).rotation().matrix() if pivot == "hinge" else None
        return LqrLaw(design, spec.wheel_joints, R_BM, name=name, **common)
    if isinstance(c, (cfg.FeedbackLinearization, cfg.EulerPd)):
        model = CubeModel.from_robot(spec)
        gains = design_gains(model, c.zeta, c.omega_n, c.alpha)
        yaw = (SinusoidalYaw(amplitude=math.radians(c.yaw_amplitude_deg), frequency=c.yaw_frequency_hz)
               if c.yaw_amplitude_deg != 0 else None)
        law = EulerPdLaw if isinstance(c, cfg.EulerPd) else FeedbackLinearizationLaw
        return law(model, gains, corner_quaternion(model.up_B), friction=spec.wheel_friction,
                    friction_compensation=c.friction_compensation, yaw_reference=yaw,
                    name=name, **common)
    raise LawError(f"controller: {c!r} is not a controller kind")


def add_estimator(wiring, e, station, bias_window: float, period: float,
                  true_state_source: str = "plant_state") -> Tuple[str, str]:
    """Add the estimator ``e``'s laws to ``wiring``, reading the station's outputs (as
    sources of the same names); returns the sources of the attitude quaternion and the
    body rate."""
    spec, cube = station.cube.robot, station.cube
    if isinstance(e, cfg.TrueState):
        law = wiring.add(TrueStateLaw.of(cube, period=period), plant_state=true_state_source)
        return f"{law.name}.quaternion", f"{law.name}.angular_velocity"
    if not spec.imus:
        raise LawError(f"estimator: robot {spec.name!r} has no IMU in its spec (imus)")
    first = spec.imus[0]
    X_BS = station.imu_poses[first.name]
    rate = first.rate
    if isinstance(e, cfg.Ahrs):
        wiring.add(lowpass_first_order(e.accel_cutoff_hz, rate, size=3, method="rc",
                                       name="ahrs_accel_lowpass"), u=f"{first.name}.accel")
        wiring.add(butterworth(e.gyro_cutoff_hz, rate, size=3, order=2, name="ahrs_gyro_butterworth"),
                   u=f"{first.name}.gyro")
        law = wiring.add(AhrsLaw(X_BS, period=1.0 / rate, kp=e.kp, ki=e.ki, bias_window=bias_window),
                         accel="ahrs_accel_lowpass.y", gyro="ahrs_gyro_butterworth.y")
    elif isinstance(e, cfg.ComplementaryFilter):
        law = wiring.add(ComplementaryLaw(X_BS, period=1.0 / rate, kp=e.kp, ki=e.ki,
                                          bias_window=bias_window),
                         accel=f"{first.name}.accel", gyro=f"{first.name}.gyro")
    elif isinstance(e, cfg.MultiAccelerometer):
        poses = [station.imu_poses[m.name] for m in spec.imus]
        law = wiring.add(MultiAccelerometerTilt(poses, period=1.0 / rate, kp=e.kp, ki=e.ki,
                                                bias_window=bias_window),
                         accels="imus.accel", gyros="imus.gyro")
    else:
        raise LawError(f"estimator: {e!r} is not an estimator kind")
    return f"{law.name}.quaternion", f"{law.name}.angular_velocity"
