"""The maximum-likelihood fit of the edge model (paper 001 eq. (31)) and the whiteness
test of its residual across frequency."""

import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import scipy.optimize
import scipy.stats

from .errors import SysidError
from .frf import FrfEstimate
from .model import edge_frf

DEFAULT_FIT_OUTPUTS = ("theta_dot", "wheel_speed")
WHITENESS_MIN_INSIDE = 0.8  # whiteness_test: the fraction of lags inside the 95 % band
# Outputs whose DC line (when the excitation has a DC offset) enters the fit.  The wheel
# speed's sensor has no bias, and G_3(0) = K_m / C_w: in periodic steady state the wheel
# equation averaged over whole periods is K_m <u> = C_w <theta_w_dot> exactly.  The
# tilt's and the rate's DC carry the sensors' residual biases (and G_1(0) = G_2(0) = 0).
DC_OUTPUTS = ("wheel_speed",)


@dataclass
class EdgeFit:
    """The ML estimate of the identifiable ratios (eq. 31)."""

    ratios: np.ndarray
    ratio_std: np.ndarray  # from the Gauss-Newton covariance, scaled by the cost
    cost: float  # V_ML
    dof: int  # real degrees of freedom: 2 x (complex residuals used) - free ratios
    residual: np.ndarray  # (n_out, K): (G_hat - G(eta)) / sigma_G, complex; 0 where unused
    used: np.ndarray  # (n_out, K) bool: which (output, line) pairs enter the cost
    model: np.ndarray  # (n_out, K) G(eta) at the lines
    outputs: Tuple[str, ...]
    weighting: str
    free: Tuple[bool, ...]
    dc: np.ndarray  # (K,) bool: the DC line (left out of the whiteness test)
    starts: int = 0
    success: bool = True

    @property
    def normalized_cost(self) -> float:
        """V_ML over its expectation dof / 2 (each complex residual |e|^2 / sigma^2 has
        mean 1): about 1 for a right model and right variances (somewhat above 1 with
        variances estimated from few periods or realizations)."""
        return 2 * self.cost / max(self.dof, 1)

    def sine_residual(self, output: str) -> np.ndarray:
        """The residual of ``output`` on the multisine's lines (DC left out)."""
        i = self.outputs.index(output)
        keep = self.used[i] & ~self.dc
        return self.residual[i, keep]


def _fit_mask(frf: FrfEstimate, outputs) -> np.ndarray:
    dc = frf.freqs_hz == 0
    return np.array([~dc | (o in DC_OUTPUTS) for o in outputs])


def _weights(frf: FrfEstimate, outputs, weighting: str) -> np.ndarray:
    """1 / sigma_G on the used (output, line) pairs, 0 elsewhere."""
    rows = [frf.index(o) for o in outputs]
    var = frf.variance(weighting)[rows]
    use = _fit_mask(frf, outputs)
    floor = 1e-12 * np.max(var[use])  # a variance that came out 0 must not divide
    return np.where(use, 1.0 / np.sqrt(np.maximum(var, floor)), 0.0)


def ml_cost(frf: FrfEstimate, ratios: Sequence[float], outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
            weighting: str = "total") -> float:
    """V_ML of eq. (31): sum over lines and outputs of |Y_R - G(eta) U_R|^2 / (sigma_G^2 |U_R|^2)."""
    rows = [frf.index(o) for o in outputs]
    Gm = edge_frf(ratios, frf.freqs_hz, frf.sample_time, outputs)
    e = (frf.G[rows] - Gm) * _weights(frf, outputs, weighting)
    return float(np.sum(np.abs(e) ** 2))


def fit_edge_model(frf: FrfEstimate, outputs: Sequence[str] = DEFAULT_FIT_OUTPUTS,
                   weighting: str = "total", initial: Optional[Sequence[float]] = None,
                   fixed: Optional[Dict[int, float]] = None, spread: float = 2.0) -> EdgeFit:
    """Minimize eq. (31) over the identifiable ratios (log-parametrized, so positive).

    The sum runs over the excited lines of ``outputs`` (and the DC line of the wheel speed
    when the FRF has one, ``DC_OUTPUTS``), each weighted by 1 / sigma_G^2 of
    ``weighting`` (``total``: eq. 30; ``noise``: eqs. 27-28).  The search runs from
    ``initial`` (the four ratios ``RATIO_NAMES``) and from every corner of
    ``initial x spread^{+-1}``, and keeps the lowest cost.  ``fixed``: ratio index ->
    value held constant (a deliberately wrong model).
    """
    if weighting not in ("total", "noise"):
        raise SysidError(f"weighting: {weighting!r} is not 'total' or 'noise'")
    for o in outputs:
        if o not in frf.outputs:
            raise SysidError(f"output {o!r} is not in the FRF's {frf.outputs}")
    outputs = tuple(outputs)
    fixed = dict(fixed or {})
    x0 = np.log(np.asarray(initial if initial is not None else np.ones(4), float))
    free = [i for i in range(4) if i not in fixed]
    rows = [frf.index(o) for o in outputs]
    Gd = frf.G[rows]
    W = _weights(frf, outputs, weighting)
    use = W > 0

    def full(z):
        x = x0.copy()
        x[free] = z
        for i, v in fixed.items():
            x[i] = math.log(v)
        return np.exp(x)

    def resid(z):
        e = ((Gd - edge_frf(full(z), frf.freqs_hz, frf.sample_time, outputs)) * W)[use]
        return np.concatenate([e.real, e.imag])

    starts = [x0[free]]
    if spread > 1 and free:
        for corner in np.ndindex(*(2,) * len(free)):
            starts.append(x0[free] + math.log(spread) * (2 * np.array(corner) - 1))
    best = None
    if not free:
        z = np.zeros(0)
        r = resid(z)
        best = scipy.optimize.OptimizeResult(x=z, cost=0.5 * float(r @ r), jac=np.zeros((r.size, 0)),
                                             success=True)
    for z0 in starts if free else []:
        try:
            sol = scipy.optimize.least_squares(resid, z0, method="lm", xtol=1e-12, ftol=1e-12,
                                               max_nfev=2000)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        raise SysidError("the fit failed from every start")
    ratios = full(best.x)
    cost = float(2 * best.cost)
    dof = 2 * int(use.sum()) - len(free)
    std = np.zeros(4)
    if free:
        J = best.jac
        try:
            cov = np.linalg.inv(J.T @ J) * max(cost / max(dof, 1), 1e-300)
            std[free] = ratios[free] * np.sqrt(np.diag(cov))  # d ratio = ratio d log(ratio)
        except np.linalg.LinAlgError:
            std[free] = np.nan
    model = edge_frf(ratios, frf.freqs_hz, frf.sample_time, outputs)
    return EdgeFit(ratios=ratios, ratio_std=std, cost=cost, dof=dof, residual=(Gd - model) * W,
                   used=use, model=model, outputs=outputs, weighting=weighting,
                   free=tuple(i in free for i in range(4)), dc=frf.freqs_hz == 0,
                   starts=len(starts), success=bool(best.success))


def whiteness_test(residual: np.ndarray, max_lag: Optional[int] = None, level: float = 0.95) -> dict:
    """Normalized autocorrelation of a residual across frequency (lags 1..max_lag).

    ``rho(m) = sum_k e_k e_{k+m}^* / sum_k |e_k|^2`` of the complex residual.
    For a white circular residual K |rho(m)|^2 is about Exp(1), so ``|rho(m)|`` lies
    within ``sqrt(-ln(1 - level) / K)`` with probability ``level``; the test passes when
    at least ``WHITENESS_MIN_INSIDE`` (80 %) of the lags do (for 12 lags a white residual
    fails that with probability 2 %).  Also the portmanteau (Ljung-Box) statistic
    ``Q = 2 K sum |rho(m)|^2`` ~ chi^2(2 max_lag) and its p-value.
    """
    e = np.asarray(residual, complex).ravel()
    K = e.size
    max_lag = max_lag or max(1, min(15, K // 4))
    # Not mean-removed: a right model's residual has zero mean, and a wrong model's
    # systematic error is often nearly constant across the lines (an error in |G| at
    # constant SNR), which a mean removal would hide.
    denom = float(np.sum(np.abs(e) ** 2))
    rho = np.array([np.sum(e[:-m] * np.conj(e[m:])) / denom for m in range(1, max_lag + 1)])
    bound = math.sqrt(-math.log(1 - level) / K)
    inside = np.abs(rho) <= bound
    Q = 2 * K * float(np.sum(np.abs(rho) ** 2))
    p = float(scipy.stats.chi2.sf(Q, 2 * max_lag))
    return {
        "lags": list(range(1, max_lag + 1)),
        "abs_rho": [float(v) for v in np.abs(rho)],
        "bound": bound,
        "fraction_inside": float(np.mean(inside)),
        "portmanteau_Q": Q,
        "portmanteau_p": p,
        "passed": bool(np.mean(inside) >= WHITENESS_MIN_INSIDE),
    }
