"""Region of attraction of an edge-balancing cube, two ways (issue #6).

``roa_analysis(scenario)`` answers "from how far off upright does the controller bring the
cube back?" for a hinge scenario with the LQR (``diagrams/cube1d_edge_lqr.yaml``)::

    result = roa_analysis("diagrams/cube1d_edge_lqr.yaml", progress=True)
    result.summary()["roa_certified_deg"], result.summary()["roa_empirical_deg"]
    plot_roa_slice(result, "docs/figures/roa_cube1d.png")

(a) Certified (``roa_certified_deg``; ``certificate``): a quadratic Lyapunov function
    V(x) = x' P x whose sublevel set {V <= rho} is proven, by sum-of-squares programs that
    Drake's ``RegionOfAttraction`` solves on polynomial models of the closed loop (the
    edge model ``cubli_drake.model.reduced.EdgeModel``, paper 000 eq. (3), with the
    saturation as a sector bound and the Taylor remainder of sin bounded), to lie in the
    region of attraction.  The number is the largest initial tilt with zero rate and
    wheel speed inside the set: sqrt(rho / P[0, 0]).  Only for ``SUPPORTED`` scenarios.
(b) Empirical (``roa_empirical_deg``; ``empirical``): the scenario's own diagram, run by
    ``cubli_drake.scenario.run.run`` from initial tilts at rest; the largest tilt that
    ends ``balanced``, bisected to ``resolution_deg`` (0.1 deg) on a process pool.  Any
    balancing scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ...model.reduced import EdgeModel
from ...scenario.parallel import JobRunner
from .certificate import (
    SOLVER_PREFERENCE,
    STATE_NAMES,
    SUPPORTED,
    Certificate,
    ClosedLoop,
    certify,
    check_supported,
    closed_loop_from_scenario,
    pick_solver,
    region_of_attraction_level,
    sample_vdot,
    taylor_remainder_slope,
    taylor_sin,
    vertex_system,
)
from .common import as_scenario, report
from .corner import (
    CornerDirection,
    DirectionalRoa,
    corner_directions,
    directional_roa,
    directional_summary,
    plot_corner_roa,
)
from .empirical import (
    EmpiricalRoa,
    Run,
    empirical_roa,
    run_job,
    sweep_jobs,
    sweep_scenario,
)

__all__ = [
    "SOLVER_PREFERENCE", "STATE_NAMES", "SUPPORTED", "Certificate", "ClosedLoop", "EdgeModel",
    "EmpiricalRoa", "RoaResult", "Run", "certify", "check_supported",
    "closed_loop_from_scenario", "empirical_roa", "pick_solver", "plot_roa_slice",
    "region_of_attraction_level", "roa_analysis", "run_job", "sample_vdot", "sweep_jobs",
    "sweep_scenario", "taylor_remainder_slope", "taylor_sin", "vertex_system",
    "CornerDirection", "DirectionalRoa", "corner_directions", "directional_roa",
    "directional_summary", "plot_corner_roa", "CORNER_NOTE",
]

# Why a corner scenario has no certificate yet (docs/verification.md).
CORNER_NOTE = ("no Lyapunov certificate for the corner yet: the 3-D loop has no isolated "
               "equilibrium (every yaw is one, with the wheel angles where the controller "
               "feeds them back, and the vertical angular momentum is conserved), so the hinge's form "
               "(V' < 0 off one point) cannot hold; the polynomial model and the split into "
               "those directions are built (analysis.roa.corner_loop), the SOS programs on "
               "it are not (docs/verification.md)")


# ----------------------------------------------------------------------------- results


@dataclass
class RoaResult:
    scenario: str
    certificate: Optional[Certificate]  # None: not certifiable (``certificate_note`` says why)
    empirical: Optional[EmpiricalRoa]
    wall_time_s: float = 0.0
    source: object = None  # the Scenario analysed
    certificate_note: str = ""
    directions: Optional[dict] = None  # corner scenarios: DirectionalRoa by direction name

    def summary(self) -> dict:
        """One JSON-ready object; keys ``roa_certified_deg``, ``roa_empirical_deg``,
        ``rho``, ``solver``, ``taylor_order`` (design.md) and the details.  Without a
        certificate ``roa_certified_deg`` is None and ``certificate_note`` says why."""
        s = self.source
        controller = getattr(s, "controller", None)
        out = {"scenario": self.scenario,
               "robot": getattr(s, "robot", None) if self.certificate is None
               else self.certificate.loop.model.robot,
               "controller": getattr(controller, "kind", "lqr")}
        if self.certificate is not None:
            out.update(self.certificate.summary())
        else:
            out.update({"roa_certified_deg": None, "certificate_note": self.certificate_note})
        if self.empirical is not None:
            out.update(self.empirical.summary())
            out["certified_inside_empirical"] = (
                None if self.certificate is None
                else bool(out["roa_certified_deg"] <= self.empirical.recovered_deg))
        else:
            out["roa_empirical_deg"] = None
            out["certified_inside_empirical"] = None
        if self.directions is not None:
            out["empirical_directions"] = directional_summary(self.directions)
        out["model"] = ("continuous loop, true state, sin -> Taylor polynomial with a "
                        "Lagrange-remainder bound, saturation as a sector bound; the "
                        "empirical sweep runs the scenario's sampled-data diagram")
        out["wall_time_s"] = self.wall_time_s
        return out


def roa_analysis(scenario, *, taylor_order: int = 3, solver: Optional[str] = None,
                 gain: str = "continuous", empirical: bool = True, resolution_deg: float = 0.1,
                 processes: Optional[int] = None, progress: bool = False,
                 directions: bool = True) -> RoaResult:
    """Both regions of attraction of a scenario.  ``scenario``: a path to a YAML file or a
    Scenario.

    The empirical estimate runs for any balancing scenario; the Lyapunov certificate only
    for ``SUPPORTED`` ones (elsewhere ``certificate`` is None and ``certificate_note``
    says why).

    taylor_order: of sin in the polynomial model (3; 5 takes minutes).  solver:
    ``Clarabel`` | ``CSDP`` | ``SCS`` (default: the first available).  gain: see
    ``closed_loop_from_scenario``.  empirical: False skips the simulation sweep.
    processes: the sweep's pool size (default: all local cores).  progress: to stderr.
    directions: for a corner scenario also the region by direction, in tilt and rate,
    with and without the fall latch (``corner.directional_roa``; ``empirical_directions``
    in the summary).
    Raises ValueError for a jump scenario (it starts lying, not tilted from balance).
    """
    t0 = time.perf_counter()
    s = as_scenario(scenario)
    if s.jump is not None:
        raise ValueError(f"roa: {s.name} is a jump scenario (it starts lying); the region of "
                         "attraction is about a balance equilibrium")
    cert, note = None, ""
    try:
        loop = closed_loop_from_scenario(s, gain=gain)
        cert = certify(loop, taylor_order=taylor_order, solver=solver, progress=progress)
    except NotImplementedError as e:
        note = f"{CORNER_NOTE}; {e}" if _on_corner(s) else f"no Lyapunov certificate: {e}"
        report(progress, note)
    else:
        report(progress, f"certified {math.degrees(cert.certified_tilt):.2f} deg "
                         f"(rho {cert.rho:.4g}, {cert.solver}, {cert.wall_time_s:.1f} s)")
    emp = empirical_roa(s, resolution_deg, processes=processes, progress=progress) if empirical else None
    dirs = None
    if empirical and directions and _on_corner(s):
        dirs = directional_roa(s, processes=processes, progress=progress)
    return RoaResult(s.name, cert, emp, time.perf_counter() - t0, source=s, certificate_note=note,
                     directions=dirs)


def _on_corner(s) -> bool:
    return s.plant.pivot == "ball" and s.initial.equilibrium == "corner"


# ------------------------------------------------------------------------------ figure


def plot_roa_slice(result: RoaResult, path,
                   tilts_deg: Sequence[float] = tuple(np.linspace(-42.0, 42.0, 15)),
                   rates: Sequence[float] = tuple(np.linspace(-8.0, 8.0, 9)),
                   processes: Optional[int] = None, progress: bool = False,
                   runs: Optional[Sequence[Run]] = None) -> dict:
    """The (theta, theta') slice at zero wheel speed: the certified set, Drake's default
    set for the unsaturated Taylor model, and the scenario diagram's recovered/fallen
    initial conditions on a coarse grid (one simulation each, on the process pool; about
    a minute on 2 cores for the default 15 x 9 grid).  ``runs``: reuse the runs of an
    earlier call instead.  Writes ``path`` (PNG; the repository's figure is
    docs/figures/roa_cube1d.png); returns the path and the runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cert = result.certificate
    if cert is None:
        raise ValueError(f"plot_roa_slice: {result.scenario} has no certificate to draw "
                         f"({result.certificate_note})")
    if runs is None:
        s = sweep_scenario(as_scenario(result.source))
        with JobRunner(processes, progress=progress) as pool:
            runs = pool.map(run_job, sweep_jobs(s, [(t, r) for r in rates for t in tilts_deg]),
                            "figure grid")
    runs = [r if isinstance(r, Run) else Run(**r) for r in runs]
    floor = math.degrees(cert.loop.model.lying_angle)
    fig, ax = plt.subplots(figsize=(8.0, 6.8))
    ok = [r for r in runs if r.balanced]
    bad = [r for r in runs if not r.balanced]
    ax.plot([r.tilt_deg for r in ok], [r.rate for r in ok], "o", color="tab:green", ms=5,
            label="simulated (full diagram): recovers")
    ax.plot([r.tilt_deg for r in bad], [r.rate for r in bad], "x", color="tab:red", ms=6,
            label="simulated (full diagram): falls")
    _ellipse(ax, cert.P, cert.rho, "tab:blue", "-", 2.0,
             f"certified set V <= rho, saturation and Taylor remainder bounded: "
             f"tilt {math.degrees(cert.certified_tilt):.1f} deg")
    if cert.P_taylor_unsaturated is not None:
        _ellipse(ax, cert.P_taylor_unsaturated, cert.rho_taylor_unsaturated, "0.45", "--", 1.0,
                 f"Drake's default V, Taylor model without saturation (not valid): "
                 f"tilt {math.degrees(cert.taylor_unsaturated_tilt):.1f} deg")
    if result.empirical is not None:
        e = result.empirical.recovered_deg
        ax.plot([-e, e], [0.0, 0.0], "|", color="k", ms=14, mew=2,
                label=f"empirical limit at rest (bisection to "
                      f"{result.empirical.resolution_deg:g} deg): {e:.1f} deg")
    for x in (-floor, floor):
        ax.axvspan(x, math.copysign(floor + 20, x), color="0.85", zorder=0)
    r_max = max(abs(r) for r in rates) + 1.0
    ax.set_xlim(-floor - 5, floor + 5)
    ax.set_ylim(-r_max, r_max)
    ax.set_xlabel("initial tilt theta [deg]   (grey: the floor)")
    ax.set_ylabel("initial rate theta' [rad/s]")
    ax.set_title(f"{result.scenario}: region of attraction, slice at wheel speed 0 "
                 f"({cert.solver}, Taylor order {cert.taylor_order})", fontsize=10)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1,
              frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"path": str(path), "runs": [r.__dict__ for r in runs]}


def _ellipse(ax, P, rho, color, ls, lw, label):
    """The slice {x' P x <= rho, w = 0} in (theta [deg], theta' [rad/s])."""
    if rho <= 0:
        return
    ev, U = np.linalg.eigh(P[:2, :2] / rho)
    a = np.linspace(0, 2 * np.pi, 300)
    pts = U @ (np.vstack([np.cos(a), np.sin(a)]) / np.sqrt(ev)[:, None])
    ax.plot(np.degrees(pts[0]), pts[1], color=color, ls=ls, lw=lw, label=label)
