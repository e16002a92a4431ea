"""Robustness: a scenario run over sampled plant uncertainty, the controller nominal.

``robustness(scenario, samples=N, seed=...)`` draws N perturbations of the real robot
(``UncertaintyRanges``; each one scenario data: ``perturbation`` and
``sensors.imu.accel.bias`` overrides, ``Sample.overrides``), runs each through the one
builder and run function on the sweep runner (``cubli_drake.scenario.parallel``: local
processes or a Dask scheduler), and linearizes each one's closed loop
(``cubli_drake.analysis.closed_loop``, the same perturbed plant, built by the same
``builder.plant_robot``).  The controller, the estimators' mounts and the supervisors keep
their nominal design.

The uncertainty (defaults; ``UncertaintyRanges``), each drawn independently:

- every link's mass and rotational inertia, each scaled by a factor uniform in
  [0.9, 1.1] (all links together);
- the body's centre of mass moved by an offset uniform in the ball of radius 2 mm;
- every IMU rotated on its mount by an angle uniform in [0, 1 deg] about a uniformly
  random axis (one rotation for all of a robot's IMUs: the sensor board);
- the accelerometers' bias: the scenario's (by default the MPU-6050 residual of
  ``laws/imu.py``) plus a per-axis offset uniform in +-5 mg (the calibration residual is
  "a few mg", ``laws/imu.py``), the same for every IMU;
- the motors' torque constant (K_t, and K_e with it) scaled by a factor uniform in
  [0.9, 1.1], the driver keeping the spec's value;
- an actuation delay (the computation and bus time from a tick's sample to its torque)
  uniform over the whole plant steps from 0 to the largest below one controller period
  that the sampled-data model holds (0 to 4 ms for a 5 ms tick on a 1 ms plant step).

What it reports (``RobustnessResult.summary``):

- the success fraction (the scenario's own ``balanced``, ``scenario.scoring``) with a
  95 % Wilson score interval (``wilson_interval``);
- the worst cases: the runs that failed, then the slowest to balance, with their
  parameters and overrides (each is reproducible with ``simulate --set``);
- the sensitivity of the score to each parameter: Spearman's rank correlation between the
  parameter and the run's badness (``badness``: its ``time_to_balance_s``, a run that did
  not balance ranked worse than every run that did), with its two-sided p-value; +1
  means a larger value of the parameter makes the run worse;
- the linear verdict over the same samples: the sampled-data loop's stability, its
  spectral radius and worst decay rate max Re(log z) / T over the modes the verdict
  counts (the conserved and ignored modes at z = 1 it lists as marginal left out), the
  smallest gain, gain-reduction, phase and delay margins over the wheel channels, and how
  often the linear verdict and the simulation agree.  The linear analysis feeds the
  controller the true state, so the IMU errors do not enter it.
"""

import copy
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Union

import numpy as np

from ..control.config import ControllerCommon
from ..laws.imu import G0, ImuConfig
from ..scenario.schema import Scenario, apply_overrides, load_scenario

WILSON_Z = 1.959963984540054  # the 97.5 % standard normal quantile: a 95 % interval
WORST_CASES = 5


class RobustnessError(ValueError):
    """A robustness study cannot run as asked; the message names the option and value."""


@dataclass
class UncertaintyRanges:
    """The half-widths of the uniform uncertainty (module docstring); ``zero()`` is the
    nominal robot, which reproduces the scenario's own run exactly."""

    mass: float = 0.10  # relative
    inertia: float = 0.10  # relative
    com_offset: float = 2e-3  # m, radius of the ball
    imu_misalignment_deg: float = 1.0  # largest angle
    accel_bias: float = 0.005 * G0  # m/s^2 per axis, about the scenario's bias
    torque_constant: float = 0.10  # relative
    # s, largest actuation delay; None: the largest whole number of plant steps the
    # sampled-data model holds (below one controller period)
    actuation_delay: Optional[float] = None

    @staticmethod
    def zero() -> "UncertaintyRanges":
        return UncertaintyRanges(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def validate(self) -> None:
        for key in ("mass", "inertia", "torque_constant"):
            v = getattr(self, key)
            if not (math.isfinite(v) and 0.0 <= v < 1.0):
                raise RobustnessError(f"uncertainty {key}: {v!r} must be in [0, 1) (relative)")
        for key in ("com_offset", "imu_misalignment_deg", "accel_bias"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0.0):
                raise RobustnessError(f"uncertainty {key}: {v!r} must be >= 0")
        d = self.actuation_delay
        if d is not None and not (math.isfinite(d) and d >= 0.0):
            raise RobustnessError(f"uncertainty actuation_delay: {d!r} must be >= 0 seconds or None")


PARAMETERS = ("mass_scale", "inertia_scale", "com_offset_x_mm", "com_offset_y_mm", "com_offset_z_mm",
              "imu_misalignment_x_deg", "imu_misalignment_y_deg", "imu_misalignment_z_deg",
              "accel_bias_x_mg", "accel_bias_y_mg", "accel_bias_z_mg", "torque_constant_scale",
              "actuation_delay_ms")


@dataclass
class Sample:
    """One draw: its parameters (``PARAMETERS``; the accelerometer bias as the offset
    from the scenario's) and the scenario overrides that make it."""

    index: int
    parameters: Dict[str, float]
    overrides: List[str]


def max_delay_steps(s: Scenario) -> int:
    """The most whole plant steps of actuation delay the sampled-data model holds: the
    loop's own delay (0 with sampled output ports, else one step) plus the extra must stay
    below one controller period.  0 for a continuous plant."""
    h = s.plant.multibody.time_step
    c = s.controller
    if not (h > 0 and isinstance(c, ControllerCommon)):
        return 0
    base = 0 if s.plant.multibody.use_sampled_output_ports else 1
    return max(0, int(math.ceil(c.period / h - 1e-9)) - 1 - base)


def _nominal_accel_bias(s: Scenario) -> List[float]:
    imu = s.sensors.imu if s.sensors.imu is not None else ImuConfig()
    return [float(b) for b in imu.accel.bias]


def sample_uncertainty(s: Scenario, n: int, seed: int = 0,
                       ranges: Optional[UncertaintyRanges] = None) -> List[Sample]:
    """``n`` independent draws (module docstring) from ``numpy.random.default_rng(seed)``."""
    ranges = ranges or UncertaintyRanges()
    ranges.validate()
    if not (isinstance(n, int) and n >= 1):
        raise RobustnessError(f"--samples {n!r}: must be a positive integer")
    h = s.plant.multibody.time_step
    steps_max = max_delay_steps(s)
    if ranges.actuation_delay is not None:
        if ranges.actuation_delay > 0 and steps_max == 0:
            raise RobustnessError(
                f"uncertainty actuation_delay: {ranges.actuation_delay!r} s needs a discrete plant "
                f"and a controller period longer than its step (plant.multibody.time_step {h!r})")
        steps_max = min(steps_max, int(math.floor(ranges.actuation_delay / h + 1e-9))) if h > 0 else 0
    rng = np.random.default_rng(seed)
    bias0 = _nominal_accel_bias(s)
    out = []
    for k in range(n):
        mass = 1.0 + ranges.mass * rng.uniform(-1.0, 1.0)
        inertia = 1.0 + ranges.inertia * rng.uniform(-1.0, 1.0)
        com = ranges.com_offset * _in_unit_ball(rng)
        axis = _unit_vector(rng)
        misalign = ranges.imu_misalignment_deg * rng.uniform(0.0, 1.0) * axis
        dbias = ranges.accel_bias * rng.uniform(-1.0, 1.0, 3)
        kt = 1.0 + ranges.torque_constant * rng.uniform(-1.0, 1.0)
        steps = int(rng.integers(0, steps_max + 1))
        delay = steps * h if steps else 0.0
        bias = [b + d for b, d in zip(bias0, dbias)]
        pert = (f"perturbation={{mass_scale: {mass!r}, inertia_scale: {inertia!r}, "
                f"com_offset: {_yaml_list(com)}, imu_misalignment_deg: {_yaml_list(misalign)}, "
                f"torque_constant_scale: {kt!r}, actuation_delay: {delay!r}}}")
        params = dict(zip(PARAMETERS, [
            mass, inertia, *(1e3 * com), *misalign, *(1e3 * dbias / G0), kt, 1e3 * delay]))
        out.append(Sample(k, {key: float(v) for key, v in params.items()},
                          [pert, f"sensors.imu.accel.bias={_yaml_list(bias)}"]))
    return out


def _in_unit_ball(rng) -> np.ndarray:
    return _unit_vector(rng) * rng.uniform(0.0, 1.0) ** (1.0 / 3.0)


def _unit_vector(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _yaml_list(v) -> str:
    return "[" + ", ".join(repr(float(c)) for c in v) + "]"


def inactive_parameters(s: Scenario) -> List[str]:
    """The parameters that cannot change ``s``'s run: the IMU's with the true state as the
    estimator (no IMU in the station), the accelerometer bias with ideal sensors
    (``sensors.noise: false``), the delay where it cannot be drawn (``max_delay_steps``)."""
    out = []
    if s.estimator.kind == "true_state":
        out += [p for p in PARAMETERS if p.startswith(("imu_misalignment", "accel_bias"))]
    elif not s.sensors.noise:
        out += [p for p in PARAMETERS if p.startswith("accel_bias")]
    if max_delay_steps(s) == 0:
        out.append("actuation_delay_ms")
    return out


def perturbed_scenario(s: Scenario, sample: Sample) -> Scenario:
    """A copy of ``s`` with the sample's overrides applied (validated like ``--set``)."""
    return apply_overrides(copy.deepcopy(s), sample.overrides)


# ------------------------------------------------------------------------------ running


def linear_verdict(s: Scenario) -> dict:
    """The sampled-data closed loop's verdict for one (perturbed) scenario (module
    docstring); ``{"error": ...}`` where the analysis does not apply."""
    from ..analysis.closed_loop import CLUSTER_TOL, closed_loop_analysis
    from ..analysis.linear import AnalysisError

    try:
        r = closed_loop_analysis(s, frequency_points=400)
    except (AnalysisError, ValueError) as e:
        return {"error": str(e)}
    z = np.asarray(r.discrete_eigenvalues, complex)
    # The marginal modes the verdict lists (at z = 1) are left out: the ones nearest 1.
    k = len(r.discrete_marginal_modes)
    if k:
        near = np.argsort(np.abs(z - 1.0))[:k]
        keep = np.ones(len(z), bool)
        keep[near[np.abs(z[near] - 1.0) <= CLUSTER_TOL * r.period]] = False
        z = z[keep]
    with np.errstate(divide="ignore"):
        decay = np.log(np.abs(z)) / r.period if len(z) else np.zeros(0)

    def pick(values, f):
        values = [v for v in values if v is not None]
        return f(values) if values else None

    m = [x.summary() for x in r.margins]
    return {
        "stable": bool(r.stable),
        "spectral_radius": float(np.max(np.abs(z))) if len(z) else 0.0,
        "worst_real_part_per_s": float(np.max(decay)) if len(z) else None,
        "gain_margin_db": pick([x["gain_margin_db"] for x in m], min),
        "gain_reduction_margin_db": pick([x["gain_reduction_margin_db"] for x in m], max),
        "phase_margin_deg": pick([x["phase_margin_deg"] for x in m], lambda v: min(v, key=abs)),
        "delay_margin_s": pick([x["delay_margin_s"] for x in m], min),
    }


def run_sample(job) -> dict:
    """One sample (a module-level function: the runner pickles it): ``job`` = (scenario,
    overrides, linear).  The simulation's score and, with ``linear``, its linear verdict."""
    from ..scenario.run import run

    s, overrides, linear = job
    s = apply_overrides(copy.deepcopy(s), overrides)
    summary = run(s).summary()
    out = {key: summary[key] for key in ("balanced", "fallen", "final_tilt_deg", "max_tilt_deg",
                                         "time_to_balance_s", "max_wheel_speed_rpm")}
    if linear:
        out["linear"] = linear_verdict(s)
    return out


@dataclass
class RobustnessResult:
    scenario: str
    samples: List[Sample]
    runs: List[dict]
    seed: int
    ranges: UncertaintyRanges
    nominal: Optional[dict] = None  # the unperturbed scenario's run (``run_sample``)
    worst: int = WORST_CASES
    inactive: List[str] = field(default_factory=list)  # ``inactive_parameters``

    @property
    def successes(self) -> int:
        return sum(bool(r["balanced"]) for r in self.runs)

    def badness(self) -> np.ndarray:
        """The score the sensitivity and the worst cases rank (``badness``)."""
        return badness(self.runs)

    def summary(self) -> dict:
        n = len(self.runs)
        k = self.successes
        lo, hi = wilson_interval(k, n)
        bad = self.badness()
        order = np.argsort(-bad, kind="stable")[:self.worst]
        X = np.array([[smp.parameters[p] for p in PARAMETERS] for smp in self.samples], float)
        out = {
            "scenario": self.scenario,
            "samples": n,
            "seed": self.seed,
            "ranges": {key: getattr(self.ranges, key) for key in UncertaintyRanges.__dataclass_fields__},
            "success_fraction": k / n,
            "successes": k,
            "confidence_interval": [lo, hi],
            "confidence_method": "Wilson score interval, 95 %",
            "nominal": self.nominal,
            "worst_cases": [dict(index=int(i), **{key: self.runs[i][key] for key in
                                                  ("balanced", "time_to_balance_s", "max_tilt_deg",
                                                   "final_tilt_deg")},
                                 linear_stable=self.runs[i].get("linear", {}).get("stable"),
                                 parameters=self.samples[i].parameters,
                                 overrides=self.samples[i].overrides) for i in order],
            "sensitivity_method": ("Spearman rank correlation of each parameter with the time "
                                   "to balance, runs that did not balance ranked worst"),
            "sensitivity": sensitivity(X, bad, PARAMETERS),
            "inactive_parameters": list(self.inactive),
            "runs": [dict(index=smp.index, balanced=bool(r["balanced"]),
                          time_to_balance_s=r["time_to_balance_s"], max_tilt_deg=r["max_tilt_deg"],
                          linear_stable=r.get("linear", {}).get("stable"),
                          parameters=smp.parameters) for smp, r in zip(self.samples, self.runs)],
        }
        for name in self.inactive:  # drawn, but cannot act: a correlation would be chance
            out["sensitivity"][name] = {"spearman": None, "p_value": None, "inactive": True}
        lin = [r["linear"] for r in self.runs if "linear" in r]
        if lin:
            ok = [v for v in lin if "error" not in v]
            stable = [v["stable"] for v in ok]
            agree = [v["stable"] == r["balanced"] for r, v in
                     ((r, r["linear"]) for r in self.runs if "linear" in r) if "error" not in v]
            ls, lh = wilson_interval(sum(stable), len(stable)) if stable else (None, None)

            def worst(key, f):
                vals = [v[key] for v in ok if v.get(key) is not None]
                return f(vals) if vals else None

            out["linear"] = {
                "analysed": len(ok),
                "errors": sorted({v["error"] for v in lin if "error" in v}),
                "stable_fraction": (sum(stable) / len(stable)) if stable else None,
                "stable_confidence_interval": [ls, lh],
                "agrees_with_simulation": (sum(agree) / len(agree)) if agree else None,
                "worst_spectral_radius": worst("spectral_radius", max),
                "worst_real_part_per_s": worst("worst_real_part_per_s", max),
                "smallest_gain_margin_db": worst("gain_margin_db", min),
                "smallest_gain_reduction_margin_db": worst("gain_reduction_margin_db", max),
                "smallest_phase_margin_deg": worst("phase_margin_deg", lambda v: min(v, key=abs)),
                "smallest_delay_margin_s": worst("delay_margin_s", min),
            }
        return out


def robustness(scenario: Union[Scenario, str], samples: int = 50, seed: int = 0,
               ranges: Optional[UncertaintyRanges] = None, processes: Optional[int] = None,
               scheduler: Optional[str] = None, linear: bool = True,
               overrides: Sequence[str] = (), progress: bool = False) -> RobustnessResult:
    """The study (module docstring) of ``scenario`` (a Scenario, or a file with
    ``overrides``): the nominal run, then ``samples`` perturbed runs on the sweep runner
    (``processes`` local workers, default all cores, or the Dask ``scheduler``; with
    ``progress``, the runner's bar on a terminal)."""
    from ..scenario.parallel import JobRunner

    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides)
    if s.controller.kind == "none":
        raise RobustnessError(f"{s.source or s.name}: controller: !NoController: there is no "
                              "balance to be robust")
    if s.perturbation is not None:
        raise RobustnessError(f"{s.source or s.name}: perturbation: the scenario is already "
                              "perturbed; the study draws its own")
    ranges = ranges or UncertaintyRanges()
    draws = sample_uncertainty(s, samples, seed, ranges)
    jobs = [(s, [], linear)] + [(s, d.overrides, linear) for d in draws]
    with JobRunner(processes, scheduler, progress) as runner:
        results = runner.map(run_sample, jobs, label=f"robustness {s.name}")
    return RobustnessResult(s.name, draws, results[1:], seed, ranges, nominal=results[0],
                            inactive=inactive_parameters(s))


def badness(runs: Sequence[dict]) -> np.ndarray:
    """Each run's time to balance [s] (``scenario.scoring``), a run that did not balance
    ranked above every run that did (1e6 s plus its peak tilt in degrees, so the
    failures rank among themselves by how far they fell)."""
    out = []
    for r in runs:
        t = r.get("time_to_balance_s")
        ok = bool(r["balanced"]) and t is not None
        out.append(float(t) if ok else 1e6 + float(r["max_tilt_deg"]))
    return np.array(out, float)


def wilson_interval(successes: int, n: int, z: float = WILSON_Z):
    """The Wilson score interval of a binomial proportion (95 % for the default z)."""
    if n <= 0:
        return (None, None)
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)  # exact at the ends
    return (lo, hi)


def sensitivity(X: np.ndarray, score: np.ndarray, names: Sequence[str]) -> Dict[str, dict]:
    """Spearman's rank correlation (and two-sided p-value) of each column of ``X`` with
    ``score``; None where a column or the score is constant."""
    from scipy.stats import spearmanr

    out = {}
    for j, name in enumerate(names):
        x = X[:, j]
        if len(x) < 3 or np.ptp(x) == 0 or np.ptp(score) == 0:
            out[name] = {"spearman": None, "p_value": None}
            continue
        rho, p = spearmanr(x, score)
        out[name] = {"spearman": float(rho), "p_value": float(p)}
    return out


# ------------------------------------------------------------------------------ reports


def _fmt(v, spec: str = ".3g", none: str = "-") -> str:
    return none if v is None else format(v, spec)


def robustness_table(out: dict) -> str:
    """The text report of one ``RobustnessResult.summary()`` (the command line's)."""
    lo, hi = out["confidence_interval"]
    lines = [f"robustness of {out['scenario']}: {out['successes']}/{out['samples']} balanced, "
             f"success fraction {out['success_fraction']:.3f} (95 % Wilson interval "
             f"{lo:.3f}-{hi:.3f}), seed {out['seed']}"]
    nom = out.get("nominal") or {}
    lines.append(f"  nominal: balanced {nom.get('balanced')}, time to balance "
                 f"{_fmt(nom.get('time_to_balance_s'))} s")
    lin = out.get("linear")
    if lin:
        lines.append(f"  linear verdict: stable {_fmt(lin['stable_fraction'], '.3f')} of "
                     f"{lin['analysed']} (agrees with the simulation on "
                     f"{_fmt(lin['agrees_with_simulation'], '.3f')}); worst spectral radius "
                     f"{_fmt(lin['worst_spectral_radius'], '.5f')}, worst Re s "
                     f"{_fmt(lin['worst_real_part_per_s'])} 1/s; smallest margins: gain "
                     f"{_fmt(lin['smallest_gain_margin_db'])} dB, reduction "
                     f"{_fmt(lin['smallest_gain_reduction_margin_db'])} dB, phase "
                     f"{_fmt(lin['smallest_phase_margin_deg'])} deg, delay "
                     f"{_fmt(lin['smallest_delay_margin_s'])} s")
        for e in lin["errors"]:
            lines.append(f"  linear analysis not applicable: {e}")
    lines.append(f"  sensitivity ({out['sensitivity_method']}):")
    for name, v in out["sensitivity"].items():
        note = "  (cannot act in this scenario)" if v.get("inactive") else ""
        lines.append(f"    {name:<24} {_fmt(v['spearman'], '+.3f'):>7}  p {_fmt(v['p_value'], '.2g')}{note}")
    lines.append("  worst cases:")
    for w in out["worst_cases"]:
        p = w["parameters"]
        lines.append(f"    #{w['index']}: balanced {w['balanced']}, time to balance "
                     f"{_fmt(w['time_to_balance_s'])} s, peak tilt {w['max_tilt_deg']:.2f} deg, "
                     f"linear stable {w['linear_stable']}; " +
                     ", ".join(f"{k} {v:.3g}" for k, v in p.items()))
    return "\n".join(lines)


def markdown_rows(outs: Sequence[dict]) -> str:
    """One Markdown table row per study summary (``docs/robustness.md``).  The most
    sensitive parameters are those whose rank correlation is significant at 5 % after a
    Bonferroni correction for the number of parameters (chance correlations are expected
    otherwise: 13 tests at 5 % find one in every second study)."""
    rows = ["| scenario | N | balanced | success (95 % Wilson) | linear stable | agree | "
            "worst radius | min delay margin [ms] | significant sensitivities (Spearman) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for o in outs:
        lo, hi = o["confidence_interval"]
        lin = o.get("linear") or {}
        alpha = 0.05 / max(1, len(o["sensitivity"]))
        sens = [(k, v["spearman"]) for k, v in o["sensitivity"].items() if v["spearman"] is not None
                and v["p_value"] is not None and v["p_value"] < alpha]
        sens.sort(key=lambda kv: -abs(kv[1]))
        top = ", ".join(f"{k} {v:+.2f}" for k, v in sens[:3]) or "none significant"
        dm = lin.get("smallest_delay_margin_s")
        rows.append(
            f"| {o['scenario']} | {o['samples']} | {o['successes']} | {o['success_fraction']:.2f} "
            f"({lo:.2f}-{hi:.2f}) | {_fmt(lin.get('stable_fraction'), '.2f')} | "
            f"{_fmt(lin.get('agrees_with_simulation'), '.2f')} | "
            f"{_fmt(lin.get('worst_spectral_radius'), '.4f')} | "
            f"{_fmt(None if dm is None else 1e3 * dm, '.1f')} | {top} |")
    return "\n".join(rows)
