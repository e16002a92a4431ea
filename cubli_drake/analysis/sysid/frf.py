"""The nonparametric frequency response and its variances (paper 001 eqs. (26)-(30))."""

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

from .errors import SysidError
from .model import OUTPUTS


def period_spectra(x: np.ndarray, N: int, periods: int, lines: np.ndarray,
                   skip_periods: int = 0) -> np.ndarray:
    """DFT of each period of ``x`` (..., samples) at ``lines``: (..., periods, K)."""
    x = np.asarray(x, float)
    start = skip_periods * N
    need = start + periods * N
    if x.shape[-1] < need:
        raise SysidError(f"{x.shape[-1]} samples, need {need} ({skip_periods} + {periods} periods of {N})")
    seg = x[..., start:need].reshape(x.shape[:-1] + (periods, N))
    return np.fft.rfft(seg, axis=-1)[..., lines] * (2.0 / N)  # amplitude-scaled


@dataclass
class FrfEstimate:
    """The nonparametric FRF of eqs. (26)-(30) at the excited lines.

    ``G`` (n_out, K) = Y_R / U_R; ``var_total`` = sigma_G^2 of eq. (30) (noise and
    nonlinear distortions, from the spread over realizations); ``var_noise`` = the same
    expression with the noise (co)variances of eqs. (27)-(28) (the spread over periods).
    ``U_R``, ``Y_R``: the averaged, reference-phase-aligned spectra; ``var_*_e`` the
    variances of e = Y_R - G U_R (what eq. 31 divides by: sigma_G^2 |U_R|^2).

    In a closed loop driven by sensor noise, each period's DFT of the noise-driven motion
    carries a transient term (its state at the period's end differs from the start) that
    telescopes in the P-period mean; the spread over periods then overstates the variance
    of the mean (most at low frequencies), and ``var_total`` can lie below
    ``var_noise``, unlike paper Fig. 8 where nonlinearities put it 5 dB above.
    """

    freqs_hz: np.ndarray
    outputs: Tuple[str, ...]
    sample_time: float
    G: np.ndarray
    U_R: np.ndarray
    Y_R: np.ndarray
    var_total: Optional[np.ndarray]  # None when R < 2
    var_noise: Optional[np.ndarray]  # None when P < 2
    realizations: int
    periods: int
    G_realizations: np.ndarray = field(default=None)  # (R, n_out, K): Y^[r] / U^[r]

    def index(self, output: str) -> int:
        return self.outputs.index(output)

    def variance(self, kind: str = "total") -> np.ndarray:
        v = self.var_total if kind == "total" else self.var_noise
        if v is None:
            raise SysidError(f"the {kind} variance needs {'R' if kind == 'total' else 'P'} >= 2")
        return v

    def snr_db(self, kind: str = "noise") -> np.ndarray:
        """20 log10 |G| / sigma_G per output and line."""
        return 20 * np.log10(np.abs(self.G) / np.sqrt(self.variance(kind)))


def _covariances(X: np.ndarray, Z: np.ndarray, axis: int) -> np.ndarray:
    """Sample covariance of the mean along ``axis``: 1/(n(n-1)) sum (X - Xm)(Z - Zm)^*."""
    n = X.shape[axis]
    dX = X - X.mean(axis=axis, keepdims=True)
    dZ = Z - Z.mean(axis=axis, keepdims=True)
    return np.sum(dX * np.conj(dZ), axis=axis) / (n * (n - 1))


def _frf_variance(G, U, s_yy, s_uu, s_yu):
    """Eq. (30): (s_YY + G s_UU G^* - s_YU G^* - G s_UY) / |U|^2, real."""
    v = s_yy.real + (np.abs(G) ** 2) * s_uu.real - 2 * np.real(s_yu * np.conj(G))
    return np.maximum(v, 0.0) / np.abs(U) ** 2


def estimate_frf(r: np.ndarray, u: np.ndarray, y: np.ndarray, samples_per_period: int,
                 lines: np.ndarray, periods: int, skip_periods: int = 0,
                 outputs: Sequence[str] = OUTPUTS, sample_time: float = 1.0) -> FrfEstimate:
    """Eqs. (26)-(30) from R realizations.

    r, u: (R, samples); y: (R, n_out, samples), each realization with ``skip_periods``
    transient periods followed by ``periods`` steady-state periods of
    ``samples_per_period`` samples.  Each realization's spectra are multiplied by
    ``e^{-j angle R(w)}`` of its reference (the phase alignment under eq. 26) before
    the realizations are averaged.
    """
    r, u, y = np.atleast_2d(r), np.atleast_2d(u), np.asarray(y, float)
    if y.ndim == 2:
        y = y[:, None, :]
    R = r.shape[0]
    if not (u.shape[0] == R and y.shape[0] == R):
        raise SysidError(f"r, u, y disagree on the number of realizations: {r.shape}, {u.shape}, {y.shape}")
    lines = np.asarray(lines)
    N, P = samples_per_period, periods
    Rs = period_spectra(r, N, P, lines, skip_periods).mean(axis=1)  # (R, K)
    align = np.exp(-1j * np.angle(Rs))  # (R, K)
    Up = period_spectra(u, N, P, lines, skip_periods) * align[:, None, :]  # (R, P, K)
    Yp = period_spectra(y, N, P, lines, skip_periods) * align[:, None, None, :]  # (R, n, P, K)
    Ur = Up.mean(axis=1)  # U^[r]: (R, K)
    Yr = Yp.mean(axis=2)  # Y^[r]: (R, n, K)
    U_R = Ur.mean(axis=0)
    Y_R = Yr.mean(axis=0)
    G = Y_R / U_R
    var_noise = var_total = None
    if P >= 2:  # eqs. (27)-(28): per realization over periods, then / R^2
        s_uu = _covariances(Up, Up, axis=1).sum(axis=0) / R ** 2
        s_yy = _covariances(Yp, Yp, axis=2).sum(axis=0) / R ** 2
        s_yu = _covariances(Yp, Up[:, None], axis=2).sum(axis=0) / R ** 2
        var_noise = _frf_variance(G, U_R, s_yy, s_uu, s_yu)
    if R >= 2:  # eq. (29) over realizations, eq. (30)
        s_uu = _covariances(Ur, Ur, axis=0)
        s_yy = _covariances(Yr, Yr, axis=0)
        s_yu = _covariances(Yr, Ur[:, None], axis=0)
        var_total = _frf_variance(G, U_R, s_yy, s_uu, s_yu)
    return FrfEstimate(freqs_hz=lines / (N * sample_time), outputs=tuple(outputs),
                       sample_time=sample_time, G=G, U_R=U_R, Y_R=Y_R, var_total=var_total,
                       var_noise=var_noise, realizations=R, periods=P,
                       G_realizations=Yr / Ur[:, None, :])
