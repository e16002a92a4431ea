"""Score the attitude estimators against the plant's true attitude.

Two motions: ``rest`` (held still: the cube hangs from its corner on the ball pivot,
or lies on the floor on the hinge) and ``rocking`` (on the hinge, driven through
theta(t) = A sin(2 pi f t) about upright by a stiff PD torque on the axle, the fast
motion that separates a single IMU from paper 001's six).  The rocking starts after the
estimators' start-up window, during which the cube is held still as on a real robot.
"""

import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from .estimation import ESTIMATORS, quat_to_rotation, tilt_error
from .estimator_wiring import add_estimators
from .plant import PlantConfig, add_cube_plant, mass_properties, set_equilibrium
from .sensors import ImuConfig


class HingeRocker(LeafSystem):
    """Generalized force on the hinge that makes it follow A sin(2 pi f (t - start)).

    tau = I (theta_ref'' + kd e' + kp e) - tau_gravity, with I the robot's moment about
    the axle (from the plant's mass properties), natural frequency ``omega``, damping
    ratio 1, and the plant's own gravity generalized force cancelled.  Output
    ``generalized_force`` has the plant's nv entries, non-zero only at the hinge.
    """

    def __init__(self, plant, q_index: int, v_index: int, inertia: float,
                 amplitude: float, frequency_hz: float, omega: float = 60.0, start: float = 0.0):
        super().__init__()
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()
        self._state = self.DeclareVectorInputPort("state", nq + nv)
        self._nq, self._nv, self._qi, self._vi = nq, nv, q_index, v_index
        self._I, self._A, self._w = inertia, amplitude, 2 * math.pi * frequency_hz
        self._kp, self._kd = omega * omega, 2 * omega
        self._start = start
        self.DeclareVectorOutputPort("generalized_force", nv, self._calc)

    def _calc(self, context, out):
        x = self._state.Eval(context)
        t = context.get_time() - self._start
        on = 1.0 if t >= 0.0 else 0.0  # held at zero before the start
        ref = on * self._A * math.sin(self._w * t)
        ref_d = on * self._A * self._w * math.cos(self._w * t)
        ref_dd = -on * self._A * self._w ** 2 * math.sin(self._w * t)
        e = ref - x[self._qi]
        e_d = ref_d - x[self._nq + self._vi]
        self._plant.SetPositions(self._scratch, x[: self._nq])
        gravity = self._plant.CalcGravityGeneralizedForces(self._scratch)
        tau = np.zeros(self._nv)
        tau[self._vi] = self._I * (ref_dd + self._kd * e_d + self._kp * e) - gravity[self._vi]
        out.SetFromVector(tau)


@dataclass
class EstimatorScore:
    name: str
    times: np.ndarray
    tilt_error: np.ndarray  # rad
    bias_estimate: np.ndarray  # (3, N) rad/s, body frame
    bias_true: np.ndarray  # (3, N) rad/s, body frame
    invalid_count: int

    def rms_tilt_error_deg(self, after: float) -> float:
        m = self.times >= after
        return float(np.degrees(np.sqrt(np.mean(self.tilt_error[m] ** 2))))

    def bias_relative_error(self, at: float) -> float:
        k = int(np.searchsorted(self.times, at))
        k = min(k, len(self.times) - 1)
        b, t = self.bias_estimate[:, k], self.bias_true[:, k]
        return float(np.linalg.norm(b - t) / np.linalg.norm(t))


@dataclass
class StudyResult:
    robot: str
    motion: str
    duration: float
    scores: Dict[str, EstimatorScore] = field(default_factory=dict)
    true_tilt_deg: Optional[np.ndarray] = None


def run_estimator_study(
    robot: str = "cubli_eth",
    motion: str = "rest",
    duration: float = 10.0,
    seed: int = 0,
    estimators: Sequence[str] = ESTIMATORS,
    imu_config: Optional[ImuConfig] = None,
    amplitude_deg: float = 20.0,
    frequency_hz: float = 2.0,
    bias_window: float = 1.0,
) -> StudyResult:
    if motion not in ("rest", "rocking"):
        raise ValueError(f"motion: {motion!r} is not 'rest' or 'rocking'")
    b = DiagramBuilder()
    pivot = "ball" if motion == "rest" else "hinge"
    cube = add_cube_plant(b, robot, PlantConfig(pivot=pivot))
    plant = cube.plant
    handles = add_estimators(b, cube, estimators, imu_config, bias_window)
    zero = b.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuators())))
    b.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    if motion == "rocking":
        mp = mass_properties(cube.robot)
        rocker = b.AddSystem(HingeRocker(
            plant, cube.pivot_joint.position_start(), cube.pivot_joint.velocity_start(),
            inertia=float(mp.I_O[0, 0]), amplitude=math.radians(amplitude_deg),
            frequency_hz=frequency_hz, start=bias_window))
        rocker.set_name("hinge_rocker")
        b.Connect(plant.get_state_output_port(), rocker.get_input_port())
        b.Connect(rocker.get_output_port(), plant.get_applied_generalized_force_input_port())
    period = 1.0 / handles.imus[0].rate
    q_logs = {n: LogVectorOutput(e.GetOutputPort("quaternion"), b, period) for n, e in handles.estimators.items()}
    bias_logs = {n: LogVectorOutput(e.GetOutputPort("gyro_bias"), b, period) for n, e in handles.estimators.items()}
    bad_logs = {n: LogVectorOutput(e.GetOutputPort("invalid_count"), b, period) for n, e in handles.estimators.items()}
    true_bias_logs = [LogVectorOutput(h.bias, b, period) for h in handles.imus]
    state_log = LogVectorOutput(plant.get_state_output_port(), b, period)
    diagram = b.Build()

    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.SetRandomContext(ctx, RandomGenerator(seed))  # before the state: it resets poses
    pc = plant.GetMyMutableContextFromRoot(ctx)
    set_equilibrium(cube, pc, "hanging" if pivot == "ball" else "upright")
    sim.AdvanceTo(duration)

    states = state_log.FindLog(ctx).data()
    scratch = plant.CreateDefaultContext()
    R_true = []
    tilt_true = []
    for k in range(states.shape[1]):
        plant.SetPositionsAndVelocities(scratch, states[:, k])
        R = plant.EvalBodyPoseInWorld(scratch, cube.body).rotation().matrix()
        R_true.append(R)
        if motion == "rocking":
            tilt_true.append(cube.pivot_joint.get_angle(scratch))
    times = state_log.FindLog(ctx).sample_times()
    R_BS = [h.X_BS.rotation().matrix() for h in handles.imus]
    gyro_bias_B = [R @ l.FindLog(ctx).data()[3:6] for R, l in zip(R_BS, true_bias_logs)]
    result = StudyResult(robot=cube.robot.name, motion=motion, duration=duration,
                         true_tilt_deg=np.degrees(tilt_true) if tilt_true else None)
    for name in handles.estimators:
        q = q_logs[name].FindLog(ctx).data()
        err = np.array([tilt_error(q[:, k], R_true[k]) for k in range(q.shape[1])])
        true_bias = np.mean(gyro_bias_B, axis=0) if name == "multi_accelerometer" else gyro_bias_B[0]
        result.scores[name] = EstimatorScore(
            name=name, times=times, tilt_error=err,
            bias_estimate=bias_logs[name].FindLog(ctx).data(), bias_true=true_bias,
            invalid_count=int(bad_logs[name].FindLog(ctx).data()[0, -1]))
    return result


def up_of(q: np.ndarray) -> np.ndarray:
    """The world's up in the body frame for an estimated quaternion."""
    return quat_to_rotation(q).T @ np.array([0.0, 0.0, 1.0])
