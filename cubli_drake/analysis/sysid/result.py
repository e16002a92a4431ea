"""What ``run_sysid`` found: the identified parameters, their errors against the plant's,
the fit's quality and the JSON summary of ``cubli-drake sysid``."""

import math
from dataclasses import dataclass, replace
from typing import Dict, List, Optional

import numpy as np

from ...model.robot import RobotSpec
from ...scenario.schema import Scenario
from .experiment import SysidRun
from .fit import EdgeFit, ml_cost
from .frf import FrfEstimate
from .model import PARAMETER_NAMES, PARAMETER_UNITS, RATIO_NAMES, EdgeGeometry, EdgeParameters
from .multisine import Multisine


@dataclass
class SysidResult:
    """Everything ``run_sysid`` found; ``summary()`` is the JSON of ``cubli-drake sysid``."""

    scenario: Scenario
    spec: RobotSpec
    multisines: List[Multisine]
    runs: List[SysidRun]
    frf: FrfEstimate
    fit: EdgeFit
    geometry: EdgeGeometry
    fix: str
    fix_value: float
    identified: EdgeParameters
    whiteness: Dict[str, dict]
    settings: dict
    wall_time_s: float
    transient_periods: int

    def parameters(self) -> Dict[str, dict]:
        """name -> identified, true, relative error, std, unit, fixed."""
        truth = self.geometry.truth.as_dict()
        ident = self.identified.as_dict()
        truth["r_h"] = self.geometry.housing_r
        ident["r_h"] = self.geometry.r_h(self.identified.m_l)
        # The ratios' standard deviations carried to the parameters (scale fixed).
        a, b, c, d = self.fit.ratios
        sa, sb, sc, sd = self.fit.ratio_std
        rel = {"Theta_hat": sa / a, "Theta_w": sb / b, "C_w": sc / c, "m_l": sd / d}
        scale_rel = {"K_m": 0.0, "Theta_w": rel["Theta_w"], "Theta": math.hypot(sa, sb) / (a + b),
                     "m_l": rel["m_l"]}[self.fix]
        std_rel = {
            "K_m": scale_rel,
            "C_w": math.hypot(rel["C_w"], scale_rel),
            "Theta": math.hypot(math.hypot(sa, sb) / (a + b), scale_rel),
            "Theta_w": math.hypot(rel["Theta_w"], scale_rel),
            "m_l": math.hypot(rel["m_l"], scale_rel),
        }
        std_rel[self.fix] = 0.0
        std_rel["r_h"] = std_rel["m_l"] * self.identified.m_l / (self.geometry.housing_mass * ident["r_h"])
        out = {}
        for name in PARAMETER_NAMES:
            x, y = float(ident[name]), float(truth[name])
            out[name] = {
                "identified": x,
                "true": y,
                "rel_error": (x - y) / y,
                "std": abs(x) * std_rel[name],
                "unit": PARAMETER_UNITS[name],
                "fixed": name == self.fix,
            }
        return out

    def ratios(self) -> Dict[str, dict]:
        truth = self.geometry.truth.ratios()
        return {n: {"identified": float(x), "true": float(t), "rel_error": float((x - t) / t),
                    "std": float(s)}
                for n, x, t, s in zip(RATIO_NAMES, self.fit.ratios, truth, self.fit.ratio_std)}

    def rescaled(self, fix: str, value: Optional[float] = None) -> "SysidResult":
        """The same fit with the unobservable scale taken from another parameter."""
        if value is None:
            value = self.geometry.truth.as_dict()[fix]
        p = EdgeParameters.from_ratios(self.fit.ratios, fix, value, self.geometry.truth.gravity)
        return replace(self, fix=fix, fix_value=float(value), identified=p)

    def snr_db(self) -> Dict[str, dict]:
        out = {}
        sines = self.frf.freqs_hz > 0
        for o in self.frf.outputs:
            i = self.frf.index(o)
            s = self.frf.snr_db("noise")[i][sines] if self.frf.var_noise is not None else None
            t = self.frf.snr_db("total")[i][sines] if self.frf.var_total is not None else None
            out[o] = {
                "noise_min_db": float(np.min(s)) if s is not None else None,
                "noise_median_db": float(np.median(s)) if s is not None else None,
                "total_min_db": float(np.min(t)) if t is not None else None,
                "total_median_db": float(np.median(t)) if t is not None else None,
            }
        return out

    def true_model_cost(self) -> float:
        return ml_cost(self.frf, self.geometry.truth.ratios(), self.fit.outputs, self.fit.weighting)

    def summary(self) -> dict:
        params = self.parameters()
        free = [n for n in PARAMETER_NAMES if not params[n]["fixed"]]
        worst = max(abs(params[n]["rel_error"]) for n in free)
        return {
            "scenario": self.scenario.name,
            "robot": self.scenario.robot,
            "pivot": self.scenario.plant.pivot,
            "estimator": self.scenario.estimator.kind,
            "controller": self.scenario.controller.kind,
            "excitation": dict(self.settings),
            "parameters": params,
            "identifiable_ratios": self.ratios(),
            "scale_fixed_by": {"parameter": self.fix, "value": self.fix_value,
                               "why": "G(s) from the current u is invariant to scaling K_m, C_w, "
                                      "Theta, Theta_w, m l together; one must be known"},
            "max_rel_error_identified": worst,
            "within_5_percent": bool(worst <= 0.05),
            "snr_db": self.snr_db(),
            "fit": {
                "outputs": list(self.fit.outputs),
                "weighting": self.fit.weighting,
                "cost": self.fit.cost,
                "dof": self.fit.dof,
                "expected_cost": self.fit.dof / 2,
                "normalized_cost": self.fit.normalized_cost,
                "true_parameter_cost": self.true_model_cost(),
                "starts": self.fit.starts,
            },
            "whiteness": self.whiteness,
            "residual_white": bool(all(w["passed"] for w in self.whiteness.values())),
            "max_abs_current_A": max(r.max_abs_current for r in self.runs),
            "max_tilt_deg": math.degrees(max(r.max_tilt for r in self.runs)),
            "fallen": bool(any(r.fallen for r in self.runs)),
            "dc_line": self.dc_line(),
            "simulated_s": self.simulated_s,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.simulated_s / self.wall_time_s if self.wall_time_s > 0 else None,
        }

    @property
    def simulated_s(self) -> float:
        return float(sum(r.simulated_s for r in self.runs))

    def dc_line(self) -> Optional[dict]:
        """The DC line of the wheel speed: mean current and wheel speed, G_3(0) = K_m / C_w."""
        if not np.any(self.frf.freqs_hz == 0):
            return None
        i = self.frf.index("wheel_speed")
        # The DFT scaling is 2 / N, and the alignment to the reference flips the DC line's
        # sign for a negative offset.
        k = 0.5 * math.copysign(1.0, self.settings["dc_offset_A"])
        return {
            "dc_offset_A": self.settings["dc_offset_A"],
            "mean_current_A": float(self.frf.U_R[0].real * k),
            "mean_wheel_speed_rad_s": float(self.frf.Y_R[i, 0].real * k),
            "G3_0_measured": float(self.frf.G[i, 0].real),
            "G3_0_model": float(self.fit.model[self.fit.outputs.index("wheel_speed"), 0].real)
            if "wheel_speed" in self.fit.outputs else None,
            "G3_0_true": float(1.0 / self.geometry.truth.ratios()[2]),
        }
