"""Score the attitude estimators against the plant's true attitude.

Two motions: ``rest`` (held still: the cube hangs from its corner on the ball pivot) and
``rocking`` (on the hinge, driven through theta(t) = A sin(2 pi f t) about upright by the
station's stiff PD drive on the axle, ``cubli_drake.station.station.HingeRocking``: the
fast motion that separates a single IMU from paper 001's six).  The rocking starts after
the estimators' start-up window, during which the cube is held still as on a real robot.

Each estimator is one Scenario run (the same station, the same ``random_seed``, so every
run sees the same sensor noise and the same bias walk: the runs log the IMUs' true biases
and the tests check that they agree), motors off, logging the estimate, its gyro-bias
estimate, its count of rejected samples, the true biases and the plant state at the
IMU rate.
"""

from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np

from ..control import config as kinds
from ..model.plant import PlantConfig
from ..model.robot import load_robot
from ..model.rotations import tilt_error
from ..scenario.builder import build
from ..scenario.run import run_diagram
from ..scenario.schema import InitialState, Scenario, Sensors
from ..station.station import HingeRocking

ESTIMATORS = ("ahrs", "complementary", "multi_accelerometer")
MOTIONS = ("rest", "rocking")
STUDY_LOGS = ("plant_state", "estimated_quaternion", "gyro_bias_estimate", "invalid_count", "imu_bias")


@dataclass
class EstimatorScore:
    name: str
    times: np.ndarray
    tilt_error: np.ndarray  # rad
    bias_estimate: np.ndarray  # (3, N) rad/s, body frame
    bias_true: np.ndarray  # (3, N) rad/s, body frame
    invalid_count: int
    # (6 n_imus, N): every IMU's true biases as logged (accel 3, gyro 3, sensor frame)
    imu_bias: Optional[np.ndarray] = field(default=None, repr=False)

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


def _estimator(e) -> object:
    if isinstance(e, str):
        if e not in ESTIMATORS:
            raise ValueError(f"estimator: {e!r} is not one of {', '.join(ESTIMATORS)}")
        return kinds.ESTIMATOR_KINDS[e]()
    if not isinstance(e, tuple(kinds.ESTIMATOR_KINDS[k] for k in ESTIMATORS)):
        raise ValueError(f"estimator: {e!r} is not one of {', '.join(ESTIMATORS)}")
    return e


def study_scenario(robot: str, motion: str, estimator, duration: float = 10.0,
                   seed: int = 0, amplitude_deg: float = 20.0, frequency_hz: float = 2.0,
                   bias_window: float = 1.0) -> Scenario:
    """One estimator's run as a Scenario: hanging on the ball pivot (``rest``) or rocked on
    the hinge from ``bias_window`` on (``rocking``), no controller, logged at the IMU rate."""
    if motion not in MOTIONS:
        raise ValueError(f"motion: {motion!r} is not 'rest' or 'rocking'")
    spec = load_robot(robot)
    if not spec.imus:
        raise ValueError(f"robot {spec.name!r} has no IMU in its spec (imus)")
    e = _estimator(estimator)
    rest = motion == "rest"
    return Scenario(
        name=f"estimators_{spec.name}_{motion}_{e.kind}",
        robot=robot,
        plant=PlantConfig.of("ball" if rest else "hinge"),
        random_seed=seed,
        duration=duration,
        estimator=e,
        sensors=Sensors(noise=True, bias_window=bias_window),
        controller=kinds.NoController(),
        rocking=None if rest else HingeRocking(amplitude_deg=amplitude_deg, frequency_hz=frequency_hz,
                                               start=bias_window),
        initial=InitialState(equilibrium="hanging" if rest else "upright"),
        log_period=1.0 / spec.imus[0].rate,
    )


def run_estimator_study(
    robot: str = "cubli_eth",
    motion: str = "rest",
    duration: float = 10.0,
    seed: int = 0,
    estimators: Sequence = ESTIMATORS,
    amplitude_deg: float = 20.0,
    frequency_hz: float = 2.0,
    bias_window: float = 1.0,
) -> StudyResult:
    """Run each of ``estimators`` (kinds, or ``cubli_drake.control.config`` estimator
    configs) on the same motion and noise, and score it against the plant."""
    result = None
    for estimator in estimators:
        s = study_scenario(robot, motion, estimator, duration, seed, amplitude_deg, frequency_hz,
                           bias_window)
        sd = build(s, logs=STUDY_LOGS)
        r = run_diagram(sd)
        cube, station = sd.cube, sd.station
        plant = cube.plant
        if result is None:
            result = StudyResult(robot=sd.spec.name, motion=motion, duration=duration)
            if motion == "rocking":
                result.true_tilt_deg = np.degrees(r.states[cube.pivot_joint.position_start()])
        scratch = plant.CreateDefaultContext()
        R_true = []
        for k in range(r.states.shape[1]):
            plant.SetPositionsAndVelocities(scratch, r.states[:, k])
            R_true.append(plant.EvalBodyPoseInWorld(scratch, cube.body).rotation().matrix())
        q = r.logs["estimated_quaternion"]
        err = np.array([tilt_error(q[:, k], R_true[k]) for k in range(q.shape[1])])
        biases = r.logs["imu_bias"]
        # Each IMU's true gyro bias (entries 3..5 of its 6) in the body frame.
        gyro_B = [station.imu_poses[name].rotation().matrix() @ biases[6 * i + 3:6 * i + 6]
                  for i, name in enumerate(station.imu_names)]
        kind = s.estimator.kind
        # What the estimator estimates: its IMU's bias, or the mean gyro's (all IMUs).
        true_bias = np.mean(gyro_B, axis=0) if kind == "multi_accelerometer" else gyro_B[0]
        result.scores[kind] = EstimatorScore(
            name=kind, times=r.times, tilt_error=err, bias_estimate=r.logs["gyro_bias_estimate"],
            bias_true=true_bias, invalid_count=int(r.logs["invalid_count"][0, -1]), imu_bias=biases)
    return result
