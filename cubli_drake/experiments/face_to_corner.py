"""Paper 001 Fig. 2, the whole jump-up (``diagrams/cubli_eth_face_to_corner.yaml``): its
robustness over noise seeds and plant perturbations, and the edge-to-corner threshold
that a sweep finds in simulation.

``robustness(n, spread)``: n runs of the chain scenario, run k with ``random_seed = k``
and the plant's masses, inertias and brake pads' friction torque each scaled by a factor
drawn uniformly from [1 - spread, 1 + spread] (``Perturbation``, ``brake.friction_torque``;
the designs keep the nominal robot).  A run succeeds when the supervisor ends in
``corner_balance`` with the tilt from the corner within the scenario's tolerance.  Runs
go to all local cores or a Dask cluster (``cubli_drake.scenario.parallel``).

``corner_threshold(brake)``: cubli_eth at rest on its edge (free pivot, no controller),
wheels 2 and 3 at the plant's design direction (``model.stage_design``) and speed w, both
brakes on at t = 0; reached when the centre of mass passes over the corner.  Bisection on
w, as the face-to-edge sweep (``experiments.sweep``).
"""

import math
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from ..control.config import NoController
from ..laws.brake import BrakeConfig
from ..model.perturbation import Perturbation
from ..model.plant import PlantConfig, nearest_support
from ..model.robot import load_robot
from ..model.stage_design import stage_spin_up
from ..scenario.builder import build
from ..scenario.run import run, run_diagram
from ..scenario.schema import BrakeTest, InitialState, Scenario, diagrams_dir, load_scenario

CHAIN_SCENARIO = "cubli_eth_face_to_corner.yaml"


@dataclass
class ChainRun:
    seed: int
    mass_scale: float
    inertia_scale: float
    brake_scale: float
    reached_corner: bool
    final_tilt_deg: float
    corner_time_s: float  # when the corner controller last took over (nan: never)
    corner_attempts: int
    modes: List[str]

    @property
    def success(self) -> bool:
        return self.reached_corner


def perturbed_chain(seed: int, mass_scale: float = 1.0, inertia_scale: float = 1.0,
                    brake_scale: float = 1.0, scenario: str = CHAIN_SCENARIO) -> Scenario:
    """The chain scenario with this seed and these scale factors on the plant."""
    s = load_scenario(diagrams_dir() / scenario)
    s.random_seed = int(seed)
    s.perturbation = Perturbation(mass_scale=mass_scale, inertia_scale=inertia_scale)
    spec = load_robot(s.robot, relative_to=s.source or None)
    nominal = s.brake.friction_torque if s.brake.friction_torque is not None else spec.brakes[0].friction_torque
    s.brake.friction_torque = nominal * brake_scale
    s.validate()
    return s


def chain_once(seed: int, mass_scale: float = 1.0, inertia_scale: float = 1.0,
               brake_scale: float = 1.0, scenario: str = CHAIN_SCENARIO) -> ChainRun:
    """One run of the chain (``perturbed_chain``), scored from its summary."""
    r = run(perturbed_chain(seed, mass_scale, inertia_scale, brake_scale, scenario))
    out = r.summary()
    corner_t = [m["t_s"] for m in out["modes"] if m["mode"] == "corner_balance"]
    ca = r.logs.get("corner_attempts")
    return ChainRun(seed, mass_scale, inertia_scale, brake_scale,
                    bool(out["reached_corner"] and out["balanced"]), out["final_tilt_deg"],
                    corner_t[-1] if corner_t else math.nan,
                    int(ca[0, -1]) + 1 if ca is not None else 0,
                    [m["mode"] for m in out["modes"]])


def _chain_job(args):
    return chain_once(*args)


def robustness(n: int = 20, spread: float = 0.05, processes: Optional[int] = None,
               scheduler: Optional[str] = None, progress: bool = False,
               scenario: str = CHAIN_SCENARIO, draw_seed: int = 2013) -> List[ChainRun]:
    """``n`` perturbed runs (module docstring); the factors come from ``draw_seed``."""
    from ..scenario.parallel import JobRunner

    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n: {n!r} must be a positive integer")
    if not (0 <= spread < 1):
        raise ValueError(f"spread: {spread!r} must be in [0, 1)")
    rng = np.random.default_rng(draw_seed)
    scales = rng.uniform(1 - spread, 1 + spread, size=(n, 3))
    jobs = [(k, float(a), float(b), float(c), scenario) for k, (a, b, c) in enumerate(scales)]
    with JobRunner(processes, scheduler, progress) as runner:
        return runner.map(_chain_job, jobs, label=f"face-to-corner robustness ({runner.workers} workers)")


def table(runs: List[ChainRun]) -> str:
    """The runs as a Markdown table, with the success rate."""
    lines = ["| seed | mass | inertia | brake | corner | final tilt [deg] | corner at [s] | corner attempts |",
             "|---:|---:|---:|---:|:---:|---:|---:|---:|"]
    for r in runs:
        lines.append(f"| {r.seed} | {r.mass_scale:.3f} | {r.inertia_scale:.3f} | {r.brake_scale:.3f} | "
                     f"{'yes' if r.success else 'no'} | {r.final_tilt_deg:.2f} | {r.corner_time_s:.3f} | "
                     f"{r.corner_attempts} |")
    ok = sum(r.success for r in runs)
    lines.append("")
    lines.append(f"success: {ok}/{len(runs)} = {100.0 * ok / len(runs):.0f} %")
    return "\n".join(lines)


# ------------------------------------------------------------------- the threshold sweep


def corner_scenario(speed: float, brake: str = "modelled", duration: float = 1.0) -> Scenario:
    """At rest on the edge, wheels 2 and 3 at ``speed`` [rad/s] (the pair's magnitude) in
    the plant's design direction, their brakes on at t = 0, no controller."""
    spec = load_robot("cubli_eth")
    direction = stage_spin_up(spec, "corner").wheel_speeds
    w = direction / np.linalg.norm(direction) * abs(speed)
    config = BrakeConfig(kind=brake, servo_delay=0.0, hold_time=0.0)
    return Scenario(
        name=f"edge_to_corner_brake_{brake}_{abs(speed):.6g}", robot="cubli_eth",
        plant=PlantConfig.of("free"), duration=duration, controller=NoController(),
        brake=config, brake_test=BrakeTest(start=0.0, brakes=[1, 2]),
        initial=InitialState(equilibrium="edge", wheel_speed=[float(v) for v in w]),
        log_period=0.002)


def corner_reached(speed: float, brake: str = "modelled") -> tuple:
    """(speed, the smallest tilt from the corner pose [rad], reached): reached when the
    centre of mass passes over the corner O (its horizontal offset from O along the edge
    changes sign)."""
    sd = build(corner_scenario(speed, brake), logs=("plant_state",))
    r = run_diagram(sd)
    plant, cube = sd.cube.plant, sd.cube
    ctx = plant.CreateDefaultContext()
    offsets = []
    d = None
    p_O = nearest_support(cube, np.zeros(3)).p_B
    for k in range(r.states.shape[1]):
        plant.SetPositionsAndVelocities(ctx, r.states[:, k])
        X = plant.EvalBodyPoseInWorld(ctx, cube.body)
        com = plant.CalcCenterOfMassPositionInWorld(ctx, [cube.model])
        if d is None:
            d = X.rotation().matrix()[:, 0] * [1.0, 1.0, 0.0]
            d /= np.linalg.norm(d)
        offsets.append(float((com - X.multiply(p_O)) @ d))
    return abs(speed), float(np.min(r.tilt)), min(offsets) <= 0.0


def _corner_job(args):
    return corner_reached(*args)


def corner_threshold(brake: str = "modelled", processes: Optional[int] = None, rounds: int = 4,
                     lo_factor: float = 0.9, hi_factor: float = 1.4) -> dict:
    """Bisection (k-section over the workers) of the lowest speed that reaches the corner,
    against the plant's momentum-and-energy threshold (``stage_spin_up``)."""
    from ..scenario.parallel import JobRunner

    w0 = stage_spin_up(load_robot("cubli_eth"), "corner").speed
    lo, hi = lo_factor * w0, hi_factor * w0
    runs = []
    with JobRunner(processes) as runner:
        ends = runner.map(_corner_job, [(lo, brake), (hi, brake)])
        runs += ends
        if ends[0][2] or not ends[1][2]:
            raise RuntimeError(f"corner_threshold: [{lo:.1f}, {hi:.1f}] rad/s does not bracket it: {ends}")
        for _ in range(rounds):
            pts = list(np.linspace(lo, hi, runner.workers + 2)[1:-1])
            res = runner.map(_corner_job, [(w, brake) for w in pts])
            runs += res
            ups = [w for w, _, ok in res if ok]
            downs = [w for w, _, ok in res if not ok]
            hi = min(ups + [hi])
            lo = max([w for w in downs if w < hi] + [lo])
    return {"brake": brake, "threshold_rad_s": 0.5 * (lo + hi), "bracket_rad_s": [lo, hi],
            "closed_form_rad_s": w0, "relative_difference": 0.5 * (lo + hi) / w0 - 1.0,
            "runs": sorted(runs)}
