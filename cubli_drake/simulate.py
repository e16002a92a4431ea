"""Run a scenario: simulate its diagram, log, and score it (the keys of design.md)."""

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from .diagram import ScenarioDiagram, build_scenario_diagram
from .estimation import tilt_error
from .plant import equilibrium_pose, set_equilibrium
from .scenario import Scenario

RPM = 60.0 / (2 * math.pi)


@dataclass
class SimulationResult:
    scenario: Scenario
    times: np.ndarray
    tilt: np.ndarray  # rad, from the equilibrium's "up" (yaw ignored)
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
            "estimator": s.estimator,
            "controller": s.controller.type,
            "duration_s": s.duration,
            "balanced": bool(not self.fallen and abs(self.tilt[-1]) <= tol),
            "fallen": bool(self.fallen),
            "final_tilt_deg": float(math.degrees(abs(self.tilt[-1]))),
            "max_tilt_deg": float(math.degrees(np.max(np.abs(self.tilt)))),
            "time_to_balance_s": t_bal if math.isfinite(t_bal) else None,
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
    """The jump's mode sequence and timing (cubli_drake.events modes)."""
    from .events import BALANCE, BRAKE, MODE_NAMES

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
    }


def set_initial_state(sd: ScenarioDiagram, context) -> None:
    """The scenario's initial state: its equilibrium, tilted about world x, with speeds."""
    s, cube = sd.scenario, sd.cube
    plant = cube.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    set_equilibrium(cube, pc, s.initial.equilibrium)
    tilt = math.radians(s.initial.tilt_deg)
    w = np.asarray(s.initial.angular_velocity, float)
    if s.plant.pivot == "hinge":
        cube.pivot_joint.set_angle(pc, cube.pivot_joint.get_angle(pc) + tilt)
        cube.pivot_joint.set_angular_rate(pc, float(w[0]))
    else:
        X = equilibrium_pose(cube, s.initial.equilibrium)
        R = RotationMatrix.MakeXRotation(tilt).multiply(X.rotation())
        if s.plant.pivot == "ball":
            from pydrake.math import RollPitchYaw

            cube.pivot_joint.set_angles(pc, RollPitchYaw(R).vector())
            cube.pivot_joint.set_angular_velocity(pc, w)
        else:
            # Tilt about the support point the equilibrium rests on (world origin).
            from .plant import _nearest_support

            sp = _nearest_support(cube, np.zeros(3))
            c_W = X.multiply(sp.p_B)
            p = c_W - R.multiply(sp.p_B)
            plant.SetFreeBodyPose(pc, cube.body, RigidTransform(R, p))
            from pydrake.multibody.math import SpatialVelocity

            # Turning about the support point c: v_Bo = w x (p_Bo - c).
            plant.SetFreeBodySpatialVelocity(pc, cube.body, SpatialVelocity(w=w, v=np.cross(w, p - c_W)))
    for joint, speed in zip(cube.wheel_joints, s.initial.wheel_speed):
        joint.set_angular_rate(pc, float(speed))
    if hasattr(sd, "initialize"):  # compiled blocks sampling at t = 0
        sd.initialize(context)


def simulate(s: Scenario, meshcat=None, progress: bool = False,
             cpp_blocks: bool = True) -> SimulationResult:
    """Build, initialize and run the scenario; ``progress`` prints to stderr.
    ``cpp_blocks``: see ``build_scenario_diagram``."""
    sd = build_scenario_diagram(s, meshcat, cpp_blocks)
    simulator = Simulator(sd.diagram)
    context = simulator.get_mutable_context()
    sd.diagram.SetRandomContext(context, RandomGenerator(s.sensors.seed))  # then the state
    set_initial_state(sd, context)
    if meshcat is not None:
        meshcat.StartRecording()
    start = time.perf_counter()
    if sd.brake is not None and getattr(sd.brake, "twin_of", sd.brake).kind == "ideal":
        _run_with_ideal_brake(sd, simulator, context, progress)
    else:
        steps = max(1, int(math.ceil(s.duration / 1.0)))
        for k in range(1, steps + 1):
            simulator.AdvanceTo(min(s.duration, k * s.duration / steps))
            _progress(progress, s, context)
    wall = time.perf_counter() - start
    if progress:
        print(file=sys.stderr)
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    return _score(sd, context, wall)


def _progress(progress: bool, s: Scenario, context) -> None:
    if progress:
        print(f"\r[simulate] {s.name}: t = {context.get_time():6.2f} / {s.duration:.2f} s",
              end="", file=sys.stderr, flush=True)


def _run_with_ideal_brake(sd: ScenarioDiagram, simulator, context, progress: bool) -> None:
    """Advance one controller period at a time and put the brake's damping (a plant
    parameter) into the plant context: the ideal, impulsive brake (cubli_drake.events)."""
    s, cube = sd.scenario, sd.cube
    plant = cube.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    joint = plant.GetJointByName(cube.robot.brakes[0].wheel_joint, cube.model)
    damping = sd.brake.GetOutputPort("damping")
    damping_context = damping.get_system().GetMyContextFromRoot(context)
    base = joint.GetDamping(pc)
    applied = base
    T = s.controller.period
    n = int(math.ceil(s.duration / T - 1e-9))
    for k in range(1, n + 1):
        simulator.AdvanceTo(min(s.duration, k * T))
        d = base + damping.Eval(damping_context)[0]
        if d != applied:
            joint.SetDamping(pc, d)
            applied = d
        if k % int(round(1.0 / T)) == 0:
            _progress(progress, s, context)


def _score(sd: ScenarioDiagram, context, wall: float) -> SimulationResult:
    s, cube, plant = sd.scenario, sd.cube, sd.cube.plant
    log = {k: v.FindLog(context) for k, v in sd.loggers.items()}
    states = log["plant_state"].data()
    times = log["plant_state"].sample_times()
    # Scored against where the robot should end: upright after a jump.
    target = ("edge" if s.plant.pivot == "free" else "upright") if s.jump.enabled else s.initial.equilibrium
    up0 = equilibrium_pose(cube, target).rotation().matrix().T @ [0, 0, 1.0]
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
        q = log["estimated_quaternion"].data()
        est_err = np.array([tilt_error(q[:, k], R_true[k]) for k in range(q.shape[1])])
    fallen = bool("fallen" in log and log["fallen"].data()[0, -1] > 0.5)
    if sd.supervisor is not None:  # a jump: "fallen" is the supervisor giving up
        from .events import STOPPED

        fallen = bool(log["mode"].data()[0, -1] == STOPPED or fallen)
    return SimulationResult(
        scenario=s, times=times, tilt=tilt, wheel_speed=wheel,
        torque=log["torque"].data() if "torque" in log else np.zeros((0, 0)),
        states=states, estimator_error=est_err, fallen=fallen, wall_time_s=wall,
        logs={k: v.data() for k, v in log.items()})
