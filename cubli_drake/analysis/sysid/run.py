"""``run_sysid``: paper 001 section IV end to end on a scenario."""

import time
from typing import Optional, Sequence

import numpy as np

from ...scenario.builder import resolve_robot
from ...scenario.parallel import run_parallel
from ...scenario.schema import Scenario, load_scenario
from .errors import SysidError
from .experiment import DEFAULT_SETTLE_S, check_scenario, realization_job
from .fit import DEFAULT_FIT_OUTPUTS, fit_edge_model, whiteness_test
from .frf import estimate_frf
from .model import OUTPUTS, SCALE_CHOICES, EdgeParameters, edge_geometry
from .multisine import (DEFAULT_AMPLITUDE_A, DEFAULT_PERIOD_S, PAPER_F_MAX_HZ, PAPER_F_MIN_HZ,
                        random_phase_multisine)
from .result import SysidResult

# The paper's experiment (paper 001 section IV): R = 4 realizations of P = 7 consecutive
# periods.
PAPER_REALIZATIONS = 4
PAPER_PERIODS = 7
AUTO_TOTAL_MIN_R = 4  # weighting "auto": the total variance from this many realizations on
# A DC line in the excitation [A]: the controller cancels most of it and the wheel settles
# at a mean speed of about -42 rad/s per A (the LQR's wheel-speed gain against it), so
# that friction, a DC effect whose corner C_w / Theta_w (0.014 Hz) lies far below the
# band, is measured on the DC line: K_m <u> = C_w <theta_w_dot>.  2 A: ~84 rad/s
# (800 rpm); the wheel then never crosses zero speed either.
DEFAULT_DC_OFFSET_A = 2.0


def run_sysid(
    path_or_scenario,
    realizations: int = PAPER_REALIZATIONS,
    periods: int = PAPER_PERIODS,
    period_s: float = DEFAULT_PERIOD_S,
    f_min: float = PAPER_F_MIN_HZ,
    f_max: float = PAPER_F_MAX_HZ,
    amplitude: float = DEFAULT_AMPLITUDE_A,
    dc_offset: float = DEFAULT_DC_OFFSET_A,
    transient_periods: int = 1,
    settle_s: float = DEFAULT_SETTLE_S,
    seed: Optional[int] = None,
    fix: str = "K_m",
    fix_value: Optional[float] = None,
    fit_outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
    weighting: str = "auto",
    initial_guess: Optional[Sequence[float]] = None,
    workers: int = 1,
    progress: bool = False,
) -> SysidResult:
    """Paper 001 section IV on a scenario file (or a loaded ``Scenario``).

    The scenario gives the closed loop (robot, hinge plant, estimator and sensors, LQR);
    the sysid settings are these arguments, defaulting to the paper's: ``realizations``
    R = 4 and ``periods`` P = 7 of a ``period_s`` = 10 s flat multisine on the 0.1 Hz grid
    from ``f_min`` 0.1 to ``f_max`` 5 Hz, ``amplitude`` [A] per line, plus ``dc_offset``
    [A] (a DC line: the wheel then runs at a mean speed and the DC line of the wheel speed
    measures C_w / K_m directly; 0 turns it off).  Each realization is its own run:
    start-up (the scenario's hold and controller start; the DC line comes on there),
    ``settle_s``, then ``transient_periods`` discarded periods and P analysed ones: with
    the defaults 4 x (1 + 3 + 80) s = 336 s simulated, ~2 min on one core.  The scenario's
    ``duration`` and ``excitation`` are not used.  ``seed``: phases and sensor noise
    (default the scenario's ``random_seed``; realization i runs with seed + 1000 i).
    ``fix``/``fix_value``: the parameter that sets the unobservable scale (package docs;
    default K_m at the spec's value).  ``fit_outputs``: which of theta, theta_dot,
    wheel_speed eq. (31) sums over; ``weighting``: ``total`` (eq. 30 from the spread over
    realizations, the paper's), ``noise`` (eqs. 27-28, the spread over periods) or
    ``auto`` (default): ``total`` from R >= 4 on, else ``noise``, since the total variance
    of R = 2 or 3 realizations has so few degrees of freedom that 1 / sigma^2 weights a
    few lines arbitrarily high.  ``initial_guess``: the four ratios the fit starts from
    (default: the nominal ones x 1.5, 0.7, 2, 0.8, i.e. not the answer; see
    ``fit_edge_model``).  ``workers`` > 1 runs realizations in parallel (spawned)
    processes (``cubli_drake.scenario.parallel``); a calling script then needs the
    ``if __name__ == "__main__":`` guard.  Raises SysidError for a scenario that is not
    the edge closed loop (``check_scenario``).
    """
    start = time.perf_counter()
    s = path_or_scenario if isinstance(path_or_scenario, Scenario) else load_scenario(path_or_scenario)
    check_scenario(s)
    if realizations < 1 or periods < 1 or transient_periods < 0:
        raise SysidError(f"realizations {realizations}, periods {periods} must be >= 1 and "
                         f"transient_periods {transient_periods} >= 0")
    if weighting == "auto":
        weighting = "total" if realizations >= AUTO_TOTAL_MIN_R else "noise"
    if weighting == "total" and realizations < 2:
        raise SysidError("weighting 'total' needs realizations >= 2 (eq. 29); use 'noise'")
    if weighting == "noise" and periods < 2:
        raise SysidError("weighting 'noise' needs periods >= 2 (eq. 27)")
    if fix not in SCALE_CHOICES:
        raise SysidError(f"fix: {fix!r} is not one of {', '.join(SCALE_CHOICES)}")
    spec = resolve_robot(s)
    seed = s.random_seed if seed is None else int(seed)
    T = s.controller.period
    rng = np.random.default_rng(seed)
    ms = [random_phase_multisine(f_min, f_max, period_s, T, amplitude, rng, dc=dc_offset)
          for _ in range(realizations)]
    total_periods = transient_periods + periods
    jobs = [(s, m, total_periods, seed + 1000 * i, settle_s, transient_periods) for i, m in enumerate(ms)]
    runs = run_parallel(realization_job, jobs, processes=max(1, min(workers, realizations)),
                        progress=progress, label=f"sysid: {realizations} realizations")
    N = ms[0].samples_per_period
    lines = np.concatenate([[0], ms[0].lines]) if dc_offset != 0 else ms[0].lines
    frf = estimate_frf(np.array([r.r for r in runs]), np.array([r.u for r in runs]),
                       np.array([r.y for r in runs]), N, lines, periods,
                       skip_periods=transient_periods, outputs=OUTPUTS, sample_time=T)
    geo = edge_geometry(spec, s.plant.gravity)
    x0 = (np.asarray(initial_guess, float) if initial_guess is not None
          else geo.truth.ratios() * np.array([1.5, 0.7, 2.0, 0.8]))
    fit = fit_edge_model(frf, fit_outputs, weighting, initial=x0)
    value = geo.truth.as_dict()[fix] if fix_value is None else float(fix_value)
    ident = EdgeParameters.from_ratios(fit.ratios, fix, value, geo.truth.gravity)
    white = {o: whiteness_test(fit.sine_residual(o)) for o in fit.outputs}
    true_state = s.estimator.kind == "true_state"
    settings = {"realizations": realizations, "periods": periods, "period_s": period_s,
                "f_min_hz": float(ms[0].freqs_hz[0]), "f_max_hz": float(ms[0].freqs_hz[-1]),
                "lines": int(len(ms[0].lines)), "amplitude_A": amplitude, "dc_offset_A": dc_offset,
                "rms_A": ms[0].rms, "transient_periods": transient_periods,
                "sample_time_s": T, "seed": seed,
                "injected": "added to the controller's current command at the motor input (Fig. 7)",
                "measurement": ("estimator and sensor models in the loop" if not true_state
                                else ("true state + Gaussian noise on the logged outputs"
                                      if s.sensors.noise else "true state, noise-free"))}
    return SysidResult(scenario=s, spec=spec, multisines=ms, runs=runs, frf=frf, fit=fit, geometry=geo,
                       fix=fix, fix_value=value, identified=ident, whiteness=white, settings=settings,
                       wall_time_s=time.perf_counter() - start, transient_periods=transient_periods)
