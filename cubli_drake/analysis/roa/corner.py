"""The empirical region of attraction of a cube on its corner, by direction (issue #18).

On its corner a cube can be tilted in any horizontal direction, and the directions differ:
tilted so that its centre of mass moves toward one of the three edges that leave the
pivot corner, that edge reaches the floor after atan(1/sqrt 2) = 35.26 deg; toward a face
(the opposite direction), the face's far corners reach it after atan(sqrt 2) = 54.74 deg.
``corner_directions`` takes both from the plant (the support points of the URDF at the
corner pose), and ``directional_roa`` measures, in each, on the scenario's full diagram
(``cubli_drake.scenario.run.run`` through ``empirical.bisect_recovery``):

- the largest initial tilt at rest that recovers (``tilt``), and the largest initial
  rate toward that direction from upright (``rate``), each bisected; the tilt sweep runs
  the scenario as it is (hand hold, estimator start-up), the rate sweep releases at once
  with the true state (``rate_release``: a hand hold would absorb the rate);
- the same with the controller's fall latch moved out of the way (``fall_limit_deg``
  ``NO_LATCH_DEG``): what the controller and the torque limit alone achieve;
- which limit bounds the region: ``fall_latch`` when the latch-free region is larger,
  ``saturation`` when the first failure without the latch ran at the torque limit,
  ``dynamics`` otherwise; and ``floor_inside`` when the floor contact (which the ball-pivot
  plant does not model: it has no floor) comes before that limit, so that a real cube
  would touch the floor inside the simulated region.

The ball-pivot plant is the cube on a frictionless spherical joint at its corner: no
floor, no contact.  Rates are about the tilt axis e_z x d (d the direction), in the sense
that tilts toward d.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np

from ...model.plant import PlantConfig, build_cube_diagram, equilibrium_pose, nearest_support, support_points
from ...scenario.builder import resolve_robot
from ...scenario.parallel import JobRunner
from .common import as_scenario, report
from .empirical import Run, bisect_recovery, sweep_scenario

NO_LATCH_DEG = 90.0  # the fall latch "out of the way": beyond the floor in every direction
TILT_GRID_DEG = tuple(np.arange(5.0, 60.0 + 1e-9, 5.0))
RATE_GRID = tuple(np.arange(0.5, 8.0 + 1e-9, 0.5))  # rad/s
SATURATED = 0.99  # a run "ran at the torque limit" when its peak torque is this fraction of it


@dataclass
class CornerDirection:
    """A horizontal direction from the corner equilibrium."""

    name: str  # "edge" or "face"
    direction: np.ndarray  # the world horizontal unit vector the centre of mass moves toward
    tilt_axis: np.ndarray  # e_z x direction: a positive tilt about it moves the COM toward it
    floor_deg: float  # the tilt at which a corner of the cube reaches the floor [deg]


def floor_tilt(rel_W: Sequence[np.ndarray], direction: np.ndarray) -> float:
    """The smallest tilt [rad] toward ``direction`` (unit, horizontal) at which one of the
    points ``rel_W`` (world, relative to the pivot's support point, at the equilibrium)
    comes down to the pivot's height.  Turning by t about e_z x d takes a point's height
    p_z to p_z cos t - (d . p) sin t, zero at t = atan2(p_z, d . p)."""
    ts = [math.atan2(p[2], float(direction @ p)) for p in rel_W if float(direction @ p) > 1e-12]
    return min(ts) if ts else math.pi


def corner_directions(scenario) -> List[CornerDirection]:
    """Toward an edge and toward a face, from the plant's support points at the corner
    pose.  The edge is the one of the three lowest neighbours of the pivot corner whose
    direction is nearest world -y (where the shipped scenarios' tilt about world x moves
    the centre of mass); the face is the opposite direction (the face between the other
    two edges)."""
    s = as_scenario(scenario)
    _, cube = build_cube_diagram(resolve_robot(s), PlantConfig.of("ball", time_step=0.0))
    R = equilibrium_pose(cube, "corner").rotation().matrix()
    pivot = nearest_support(cube, np.zeros(3))
    rel = [R @ (p.p_B - pivot.p_B) for p in support_points(cube)]
    rel = [p for p in rel if np.linalg.norm(p) > 1e-9]
    z_min = min(p[2] for p in rel)
    edges = [p for p in rel if p[2] < z_min + 1e-6]
    dirs = [np.array([p[0], p[1], 0.0]) / math.hypot(p[0], p[1]) for p in edges]
    edge = max(dirs, key=lambda d: -d[1])
    out = []
    for name, d in (("edge", edge), ("face", -edge)):
        axis = np.cross([0.0, 0.0, 1.0], d)
        out.append(CornerDirection(name, d, axis, math.degrees(floor_tilt(rel, d))))
    return out


@dataclass
class Bracket:
    """The largest value that recovered (``lo``) below the smallest that did not (``hi``)."""

    lo: float
    hi: float
    runs: List[Run] = field(default_factory=list)


@dataclass
class DirectionalRoa:
    direction: CornerDirection
    fall_limit_deg: float
    torque_limit: float  # the controller's clip [N m]
    tilt: Bracket  # initial tilt at rest [deg]
    tilt_no_latch: Bracket
    rate: Bracket  # initial rate from upright [rad/s]
    rate_no_latch: Bracket
    tilt_resolution_deg: float
    rate_resolution: float

    def limit(self, latched: Bracket, free: Bracket, resolution: float) -> str:
        """What bounds the region (module docstring)."""
        if free.lo > latched.hi + resolution:
            return "fall_latch"
        first = [r for r in free.runs if not r.balanced]
        peak = max((r.max_torque_Nm for r in first if np.isfinite(r.max_torque_Nm)), default=0.0)
        return "saturation" if peak >= SATURATED * self.torque_limit else "dynamics"

    def summary(self) -> dict:
        d = self.direction
        tilt_limit = self.limit(self.tilt, self.tilt_no_latch, self.tilt_resolution_deg)
        rate_limit = self.limit(self.rate, self.rate_no_latch, self.rate_resolution)
        return {
            "direction_W": d.direction.tolist(),
            "tilt_axis_W": d.tilt_axis.tolist(),
            "floor_contact_deg": d.floor_deg,
            "tilt_recovered_deg": self.tilt.lo,
            "tilt_first_failure_deg": _json(self.tilt.hi),
            "tilt_limited_by": tilt_limit,
            "tilt_recovered_without_fall_latch_deg": self.tilt_no_latch.lo,
            "tilt_first_failure_without_fall_latch_deg": _json(self.tilt_no_latch.hi),
            "tilt_limited_by_without_fall_latch": self.limit(self.tilt_no_latch, self.tilt_no_latch,
                                                             self.tilt_resolution_deg),
            # The floor (absent from the ball-pivot plant) comes first: a real cube would
            # touch it inside the simulated region.
            "floor_inside_tilt_region": bool(d.floor_deg < self.tilt.lo),
            "rate_recovered_rad_s": self.rate.lo,
            "rate_first_failure_rad_s": _json(self.rate.hi),
            "rate_limited_by": rate_limit,
            "rate_recovered_without_fall_latch_rad_s": self.rate_no_latch.lo,
            "rate_limited_by_without_fall_latch": self.limit(self.rate_no_latch, self.rate_no_latch,
                                                             self.rate_resolution),
            "max_tilt_at_rate_recovered_deg": _max_tilt(self.rate),
            "runs": sum(len(b.runs) for b in (self.tilt, self.tilt_no_latch, self.rate,
                                               self.rate_no_latch)),
        }


def _json(x):
    return float(x) if math.isfinite(x) else None


def _max_tilt(b: Bracket) -> Optional[float]:
    """The largest tilt reached by the run at the recovered rate."""
    ok = [r for r in b.runs if r.balanced and abs(r.rate - b.lo) < 1e-12]
    return float(ok[0].max_tilt_deg) if ok else None


def _directed(s, d: CornerDirection, along: str, fall_limit_deg: Optional[float] = None):
    """The sweep's scenario toward ``d``.  A rate sweep releases at t = 0 with the
    controller on and the true state (``rate_release``)."""
    t = copy.deepcopy(s)
    t.initial.tilt_axis = d.tilt_axis.tolist()
    if fall_limit_deg is not None:
        t.controller.fall_limit_deg = float(fall_limit_deg)
    if along == "rate":
        rate_release(t)
    return t


def rate_release(s) -> None:
    """In place: no hand hold, the controller on from t = 0, the true-state estimator.
    A hand hold (the shipped corner scenarios hold the cube for the estimators' 1 s
    start-up) would absorb an initial rate; released at once, the estimators have not
    averaged their gyro bias yet, so the rate sweep feeds the controller the true state."""
    from ...control import config as cfg

    s.initial.hold_until = 0.0
    s.controller.start = 0.0
    s.estimator = cfg.TrueState()


def directional_roa(scenario, *, names: Sequence[str] = ("edge", "face"),
                    tilt_resolution_deg: float = 0.25, rate_resolution: float = 0.05,
                    tilt_grid_deg: Sequence[float] = TILT_GRID_DEG,
                    rate_grid: Sequence[float] = RATE_GRID, processes: Optional[int] = None,
                    progress: bool = False) -> Dict[str, DirectionalRoa]:
    """The empirical region of attraction of a corner scenario in each direction of
    ``names`` (``corner_directions``), in tilt at rest and in rate from upright, with
    and without the fall latch (module docstring)."""
    from ...control.factory import torque_limit

    t0 = time.perf_counter()
    s = sweep_scenario(as_scenario(scenario))
    if s.plant.pivot != "ball" or s.initial.equilibrium != "corner":
        raise ValueError(f"directional_roa: {s.name}: needs plant.pivot ball and "
                         f"initial.equilibrium corner, got {s.plant.pivot!r}, "
                         f"{s.initial.equilibrium!r}")
    dirs = {d.name: d for d in corner_directions(s)}
    bad = [n for n in names if n not in dirs]
    if bad:
        raise ValueError(f"directional_roa: names: {bad!r} not among {', '.join(dirs)}")
    limit = torque_limit(s.controller, resolve_robot(s))
    out = {}
    with JobRunner(processes, progress=progress) as pool:
        for n in names:
            d = dirs[n]
            brackets = []
            for along, grid, res in (("tilt", tilt_grid_deg, tilt_resolution_deg),
                                     ("rate", rate_grid, rate_resolution)):
                for latch in (None, NO_LATCH_DEG):
                    lo, hi, runs = bisect_recovery(pool, _directed(s, d, along, latch), grid, along,
                                                   res, progress)
                    brackets.append(Bracket(lo, hi, runs))
            out[n] = DirectionalRoa(d, s.controller.fall_limit_deg, limit, brackets[0], brackets[1],
                                    brackets[2], brackets[3], tilt_resolution_deg, rate_resolution)
            report(progress, f"{s.name} toward {n}: tilt {brackets[0].lo:.2f} deg "
                             f"({brackets[1].lo:.2f} without the latch), rate {brackets[2].lo:.2f} "
                             f"rad/s, {time.perf_counter() - t0:.0f} s")
    return out


def directional_summary(result: Dict[str, DirectionalRoa]) -> dict:
    return {n: r.summary() for n, r in result.items()}


def plot_corner_roa(result: Dict[str, DirectionalRoa], path, title: str = "") -> str:
    """The directional region: per direction, every simulated initial tilt (at rest) and
    rate (from upright), recovered or not, with and without the fall latch; the fall
    latch and each direction's floor contact marked.  Writes ``path`` (PNG; the
    repository's figure is docs/figures/roa_corner.png)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    names = list(result)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 1.6 + 1.3 * len(names)))
    for ax, along in zip(axes, ("tilt", "rate")):
        for k, n in enumerate(names):
            r = result[n]
            for off, b, label in ((0.15, getattr(r, along), "fall latch on"),
                                  (-0.15, getattr(r, f"{along}_no_latch"), "fall latch off")):
                key = (lambda x: x.tilt_deg) if along == "tilt" else (lambda x: x.rate)
                ok = [key(x) for x in b.runs if x.balanced]
                bad = [key(x) for x in b.runs if not x.balanced]
                ax.plot(ok, [k + off] * len(ok), "o", color="tab:green", ms=4)
                ax.plot(bad, [k + off] * len(bad), "x", color="tab:red", ms=5)
                ax.plot([b.lo, b.lo], [k + off - 0.1, k + off + 0.1], color="k", lw=2)
                ax.annotate(f"{b.lo:.2f} ({label})", (b.lo, k + off), xytext=(4, 3),
                            textcoords="offset points", fontsize=7)
            if along == "tilt":
                ax.plot([r.direction.floor_deg] * 2, [k - 0.35, k + 0.35], color="tab:brown", lw=3)
        if along == "tilt":
            fl = result[names[0]].fall_limit_deg
            ax.axvline(fl, color="tab:orange", ls="--", lw=1)
            ax.set_xlabel("initial tilt at rest [deg]  (orange: fall latch; brown: floor contact)")
        else:
            ax.set_xlabel("initial rate toward the direction, from upright [rad/s]")
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels([f"toward {n}" for n in names])
        ax.set_ylim(-0.6, len(names) - 0.4)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], "o", color="tab:green", label="recovers (full diagram)")
    axes[0].plot([], [], "x", color="tab:red", label="falls")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(title or "corner: empirical region of attraction by direction", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
