"""A run's logs and its score: the tilt from the target, the wheel speeds, the jump's modes.

``SimulationResult.summary()`` is the JSON object of ``cubli-drake simulate --json``: keys
``balanced``, ``final_tilt_deg``, ``max_tilt_deg``, ``time_to_balance_s``,
``released_at_s``, ``settling_time_s``, ``settling_tolerance_deg``,
``max_wheel_speed_rpm``, ``jumped``, ``estimator_rms_error_deg``, ``wall_time_s``,
``realtime_factor`` and more.

Times: ``time_to_balance_s`` is absolute (from t = 0): the first time after which the
tilt stays within ``balance_tolerance_deg``. ``released_at_s`` is when the hand hold
lets go (``initial.hold_until``; 0 without a hold), and ``settling_time_s`` counts from
then, as the papers' settling times do: ``time_to_balance_s - released_at_s``, or 0 if
the tilt was already within the tolerance at the release, with the tolerance stated as
``settling_tolerance_deg``.
"""

import math
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from ..laws.chain import CHAIN_MODE_NAMES as MODE_NAMES
from ..laws.chain import CORNER_BALANCE
from ..laws.supervisor import BALANCE, BRAKE, STOPPED
from ..model.plant import equilibrium_pose
from ..model.rotations import tilt_error
from .schema import Scenario

RPM = 60.0 / (2 * math.pi)


@dataclass
class SimulationResult:
    scenario: Scenario
    times: np.ndarray
    tilt: np.ndarray  # rad, from the target equilibrium's "up" (yaw ignored)
    wheel_speed: np.ndarray  # (n, N) rad/s
    torque: np.ndarray  # (n, N) N m applied
    states: np.ndarray  # (nq + nv, N)
    estimator_error: Optional[np.ndarray]  # rad, tilt error of the estimate
    fallen: bool
    wall_time_s: float
    logs: Dict[str, np.ndarray] = field(default_factory=dict)

    def time_to_balance(self, tolerance: float) -> float:
        """First time after which the tilt stays within ``tolerance`` (inf if never)."""
        outside = np.nonzero(np.abs(self.tilt) > tolerance)[0]
        if len(outside) == 0:
            return 0.0
        k = outside[-1] + 1
        return float(self.times[k]) if k < len(self.times) else math.inf

    def summary(self) -> dict:
        s = self.scenario
        tol = math.radians(s.balance_tolerance_deg)
        t_bal = self.time_to_balance(tol)
        out = {
            "scenario": s.name,
            "robot": s.robot,
            "pivot": s.plant.pivot,
            "estimator": s.estimator_kind,
            "controller": s.controller_kind,
            "duration_s": s.duration,
            "balanced": bool(not self.fallen and abs(self.tilt[-1]) <= tol),
            "fallen": bool(self.fallen),
            "final_tilt_deg": float(math.degrees(abs(self.tilt[-1]))),
            "max_tilt_deg": float(math.degrees(np.max(np.abs(self.tilt)))),
            "time_to_balance_s": t_bal if math.isfinite(t_bal) else None,
            "released_at_s": float(s.initial.hold_until),
            "settling_time_s": (max(t_bal, s.initial.hold_until) - s.initial.hold_until
                                if math.isfinite(t_bal) else None),
            "settling_tolerance_deg": float(s.balance_tolerance_deg),
            "max_wheel_speed_rpm": float(np.max(np.abs(self.wheel_speed)) * RPM) if self.wheel_speed.size else 0.0,
            "max_torque_Nm": float(np.max(np.abs(self.torque))) if self.torque.size else 0.0,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": s.duration / self.wall_time_s if self.wall_time_s > 0 else None,
        }
        if "mode" in self.logs:
            out.update(jump_summary(self.times, self.logs["mode"][0], self.logs["attempts"][0]))
        if self.estimator_error is not None:
            m = self.times >= s.sensors.bias_window + 1.0
            err = self.estimator_error[m] if np.any(m) else self.estimator_error
            out["estimator_rms_error_deg"] = float(np.degrees(np.sqrt(np.mean(err ** 2))))
        return out


def jump_summary(times, mode, attempts) -> dict:
    """The jump's mode sequence and timing (``cubli_drake.laws.supervisor`` modes)."""
    seq = []
    for k in range(len(mode)):
        m = int(round(mode[k]))
        if not seq or seq[-1][0] != MODE_NAMES[m]:
            seq.append((MODE_NAMES[m], float(times[k])))
    brake_t = [t for name, t in seq if name == MODE_NAMES[BRAKE]]
    balance_t = [t for name, t in seq if name == MODE_NAMES[BALANCE]]
    return {
        # up and caught: the supervisor ended in balance (a catch that fell back is not)
        "jumped": bool(seq) and seq[-1][0] == MODE_NAMES[BALANCE],
        "modes": [{"mode": name, "t_s": t} for name, t in seq],
        "brake_time_s": brake_t[-1] if brake_t else None,
        "capture_time_s": balance_t[-1] if balance_t else None,
        "attempts": int(attempts[-1]) + 1 if len(attempts) else 0,
        # the whole chain (cubli_drake.laws.chain): ended balancing on the corner
        "reached_corner": bool(seq) and seq[-1][0] == MODE_NAMES[CORNER_BALANCE],
    }


def score(sd, context, wall: float) -> SimulationResult:
    """The result of a finished run of the ScenarioDiagram ``sd`` in ``context``."""
    s, cube = sd.scenario, sd.cube
    plant = cube.plant
    if sd.logs is None or "plant_state" not in sd.logs:
        raise ValueError(f"{s.name or 'scenario'}: the run logged no plant_state (build's logs): "
                         "nothing to score")
    times, log = sd.logs.read(context)
    states = log["plant_state"]
    up0 = equilibrium_pose(cube, s.target_equilibrium()).rotation().matrix().T @ [0, 0, 1.0]
    scratch = plant.CreateDefaultContext()
    tilt = np.empty(len(times))
    R_true = []
    for k in range(len(times)):
        plant.SetPositionsAndVelocities(scratch, states[:, k])
        R = plant.EvalBodyPoseInWorld(scratch, cube.body).rotation().matrix()
        R_true.append(R)
        up = R.T @ [0, 0, 1.0]
        tilt[k] = math.acos(max(-1.0, min(1.0, float(up @ up0))))
    nq = plant.num_positions()
    wheel = np.array([states[nq + j.velocity_start()] for j in cube.wheel_joints])
    est_err = None
    if "estimated_quaternion" in log:
        q = log["estimated_quaternion"]
        est_err = np.array([tilt_error(q[:, k], R_true[k]) for k in range(q.shape[1])])
    fallen = bool("fallen" in log and log["fallen"][0, -1] > 0.5)
    if "mode" in log:  # a jump: "fallen" is also the supervisor giving up
        fallen = bool(log["mode"][0, -1] == STOPPED or fallen)
    return SimulationResult(
        scenario=s, times=times, tilt=tilt, wheel_speed=wheel,
        torque=log["torque"] if "torque" in log else np.zeros((0, 0)),
        states=states, estimator_error=est_err, fallen=fallen, wall_time_s=wall,
        logs=log)
