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

``faults`` (with an estimator or a controller): what the faults did (``fault_summary``):
the scenario's faults, the estimator's invalid samples, the samples the controller held
still on, and whether, when and why it cut its torque for good (``docs/faults.md``).
"""

import math
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from ..laws.chain import CHAIN_MODE_NAMES as MODE_NAMES
from ..laws.chain import CORNER_BALANCE
from ..laws.controller import NONE, SHUTDOWN_REASONS
from ..laws.faults import tag
from ..laws.supervisor import BALANCE, BRAKE, STOPPED
from ..model.plant import equilibrium_pose
from ..model.rotations import quat_to_rotation, rpy_from_rotation, tilt_between, tilt_error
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
    # From the logged plant state, for the figures (``score`` fills them; None otherwise):
    # roll, pitch, yaw [rad] (Drake's R = Rz(yaw) Ry(pitch) Rx(roll)) of R_WB R_WE^T, the
    # body's rotation away from the target equilibrium E in world axes (yaw unwrapped; on
    # the hinge the roll is the signed tilt about the axle, world x).
    attitude: Optional[np.ndarray] = None  # (3, N) rad
    angular_velocity_W: Optional[np.ndarray] = None  # (3, N) rad/s, the body's, world axes
    body_rate: Optional[np.ndarray] = None  # (3, N) rad/s, the body's, body axes
    wheel_angle: Optional[np.ndarray] = None  # (n, N) rad, relative to the body
    # The same yaw of the controller's logged reference (paper 003 Exp. 2), if logged,
    # mapped from the estimator's world to the true one; NaN before the controller starts.
    yaw_reference: Optional[np.ndarray] = None  # (N,) rad
    # The whole jump-up (``Scenario.corner``): the tilt from the edge equilibrium's "up"
    # as well (``tilt`` is from the corner's), the stage the figure shows first.
    tilt_from_edge: Optional[np.ndarray] = None  # (N,) rad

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
        if s.faults or "shutdown" in self.logs or "invalid_count" in self.logs:
            out["faults"] = fault_summary(s, self.times, self.logs)
        if self.estimator_error is not None:
            m = self.times >= s.sensors.bias_window + 1.0
            err = self.estimator_error[m] if np.any(m) else self.estimator_error
            out["estimator_rms_error_deg"] = float(np.degrees(np.sqrt(np.mean(err ** 2))))
        return out


def fault_summary(s: Scenario, times, logs) -> dict:
    """The faults' section of the summary: ``injected`` (each fault's tag, start and end
    [s]), ``estimator_invalid_samples`` (the estimator's invalid_count at the end; None
    without an estimator), ``controller`` (``held_samples``: the ticks it held still on a
    bad sample; ``shut_down``; ``shutdown_reason``,
    one of ``SHUTDOWN_REASONS``; ``shutdown_time_s``: the first logged time with it)."""
    out = {"injected": [{"kind": tag(f)[1:], "start_s": float(f.start),
                         "end_s": float(f.start + f.duration) if math.isfinite(f.duration) else None}
                        for f in s.faults]}
    out["estimator_invalid_samples"] = (int(logs["invalid_count"][0, -1])
                                        if "invalid_count" in logs else None)
    if "shutdown" in logs:
        reason = np.rint(logs["shutdown"][0]).astype(int)
        cut = np.nonzero(reason != NONE)[0]
        out["controller"] = {
            "held_samples": int(logs["held_samples"][0, -1]) if "held_samples" in logs else None,
            "shut_down": bool(len(cut)),
            "shutdown_reason": SHUTDOWN_REASONS[reason[-1]],
            "shutdown_time_s": float(times[cut[0]]) if len(cut) else None,
        }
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
    R_WE = equilibrium_pose(cube, s.target_equilibrium()).rotation().matrix()
    up0 = R_WE.T @ [0, 0, 1.0]
    up_edge = (equilibrium_pose(cube, "edge").rotation().matrix().T @ [0, 0, 1.0]
               if s.corner is not None else None)
    tilt_edge = np.empty(len(times)) if up_edge is not None else None
    scratch = plant.CreateDefaultContext()
    tilt = np.empty(len(times))
    attitude = np.empty((3, len(times)))
    w_W = np.empty((3, len(times)))
    body_rate = np.empty((3, len(times)))
    R_true = []
    for k in range(len(times)):
        plant.SetPositionsAndVelocities(scratch, states[:, k])
        R = plant.EvalBodyPoseInWorld(scratch, cube.body).rotation().matrix()
        R_true.append(R)
        up = R.T @ [0, 0, 1.0]
        tilt[k] = tilt_between(up, up0)
        if tilt_edge is not None:
            tilt_edge[k] = tilt_between(up, up_edge)
        attitude[:, k] = rpy_from_rotation(R @ R_WE.T)
        w_W[:, k] = plant.EvalBodySpatialVelocityInWorld(scratch, cube.body).rotational()
        body_rate[:, k] = R.T @ w_W[:, k]
    attitude[2] = np.unwrap(attitude[2])
    nq = plant.num_positions()
    wheel = np.array([states[nq + j.velocity_start()] for j in cube.wheel_joints])
    wheel_angle = np.array([states[j.position_start()] for j in cube.wheel_joints])
    yaw_ref = None
    if "reference_quaternion" in log:
        # The reference R_ŴR is in the estimator's world Ŵ; in the true world it is
        # R_WB R_ŴB^T R_ŴR (the estimate logged at the same sample).  NaN before the
        # controller starts (it latches its reference then).
        q = log["reference_quaternion"]
        q_est = log.get("estimated_quaternion")
        yaw_ref = np.full(q.shape[1], np.nan)
        start = getattr(s.controller, "start", 0.0)
        # (a start at 0 latches at Initialize; a later one at its tick, after the
        # logger's sample at that instant)
        for k in np.flatnonzero(times >= 0.0 if start <= 0.0 else times > start + 1e-9):
            R_WR = quat_to_rotation(q[:, k])
            if q_est is not None:
                R_WR = R_true[k] @ quat_to_rotation(q_est[:, k]).T @ R_WR
            yaw_ref[k] = rpy_from_rotation(R_WR @ R_WE.T)[2]
        on = ~np.isnan(yaw_ref)
        yaw_ref[on] = np.unwrap(yaw_ref[on])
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
        logs=log, attitude=attitude, angular_velocity_W=w_W, body_rate=body_rate,
        wheel_angle=wheel_angle, yaw_reference=yaw_ref, tilt_from_edge=tilt_edge)
