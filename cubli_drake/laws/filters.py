"""Discrete-time signal filters (low-pass, Butterworth) as laws.

Paper 000 (Liao et al. 2020, section 3.4, eq. 21) filters the accelerometer with a
first-order low pass (25 Hz cut-off) and the gyro with a second-order Butterworth
(40 Hz cut-off), both sampled at 200 Hz.  This module designs such filters from a
cut-off frequency and a sample rate with ``scipy.signal`` and runs a transfer function on
``size`` channels independently as a ``LinearFilter`` law.

Units: frequencies are in Hz at this API's edge (``cutoff_hz``, ``sample_rate_hz``), as
filters are specified; the law runs in seconds (period ``1 / sample_rate_hz``).
Coefficients ``(b, a)`` are in ``scipy.signal`` convention, in powers of z^-1 with
``a[0] == 1``: ``a[0] y[k] + a[1] y[k-1] + ... = b[0] u[k] + b[1] u[k-1] + ...``, as in
``scipy.signal.lfilter``; b and a may differ in length.

Timing (the law's tick semantics, checked in ``tests/test_filters.py``): the law holds
its input sample as state, like a zero-order hold before a discrete linear system.  At
the tick at t_k it takes u[k] = u(t_k) while the filter state steps with the previously
held u[k-1]: x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k] (state update and
feed-through from the same samples, as in ``scipy.signal.lfilter``), and y[k] is output
from just after t_k up to and including t_(k+1).  A consumer at the same rate therefore
sees y[k] at t_(k+1): one sample period of delay, as with any discrete block.

The arithmetic runs channel by channel, left to right, exactly as Eigen evaluates Drake's
``LinearSystem`` with a block-diagonal A (tested bit for bit).
"""

from __future__ import annotations

import math
import warnings
from numbers import Integral
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import scipy.signal
from ..model import scalar
from .base import Law, ports

Coefficients = Tuple[np.ndarray, np.ndarray]

INPUT_PORT = "u"
OUTPUT_PORT = "y"


# --- validation -------------------------------------------------------------------


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r} must be a positive number") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}: {v!r} must be positive and finite")
    return v


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
        raise ValueError(f"{name}: {value!r} must be a positive int")
    return int(value)


def _cutoff_and_rate(cutoff_hz, sample_rate_hz) -> Tuple[float, float]:
    fs = _positive("sample_rate_hz", sample_rate_hz)
    fc = _positive("cutoff_hz", cutoff_hz)
    nyquist = fs / 2.0
    if fc >= nyquist:
        raise ValueError(
            f"cutoff_hz: {fc!r} must be below the Nyquist frequency {nyquist!r} Hz "
            f"(sample_rate_hz / 2)"
        )
    return fc, fs


def _coefficients(b, a) -> Coefficients:
    """Validated copies of (b, a), normalised so that a[0] == 1, of equal length."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    for name, c in (("b", b), ("a", a)):
        if c.ndim != 1 or c.size == 0 or not np.all(np.isfinite(c)):
            raise ValueError(f"{name}: {c.tolist()!r} must be a non-empty 1-D finite array")
    if a[0] == 0.0:
        raise ValueError(f"a: {a.tolist()!r} must have a[0] != 0")
    if not np.any(b):
        raise ValueError(f"b: {b.tolist()!r} must not be all zeros")
    poles = np.roots(a) if a.size > 1 else np.zeros(0)
    if np.any(np.abs(poles) >= 1.0):
        raise ValueError(
            f"a: {a.tolist()!r} has poles {np.round(poles, 6).tolist()!r} on or outside "
            "the unit circle; the filter is not stable"
        )
    # Powers of z^-1: pad the shorter one at the end (tf2ss reads its arguments as
    # polynomials in z and would pad at the front, adding a delay to a shorter b).
    n = max(b.size, a.size)
    b = np.pad(b, (0, n - b.size))
    a = np.pad(a, (0, n - a.size))
    return b / a[0], a / a[0]


# --- design -----------------------------------------------------------------------


def design_lowpass_first_order(
    cutoff_hz: float, sample_rate_hz: float, method: str = "bilinear"
) -> Coefficients:
    """First-order low pass ``(b, a)`` with cut-off ``cutoff_hz`` at ``sample_rate_hz``.

    method:
      - ``"bilinear"``: ``scipy.signal.butter(1, cutoff_hz, fs=sample_rate_hz)``, the
        bilinear transform of 1 / (1 + s / w_c) with prewarping, so the gain is exactly
        1 / sqrt(2) (-3.01 dB) at ``cutoff_hz``.  Two numerator taps:
        ``y[k] = b0 (u[k] + u[k-1]) - a1 y[k-1]``.
      - ``"rc"``: the single-tap RC / exponential-smoothing form
        ``y[k] = alpha u[k] + (1 - alpha) y[k-1]``, ``alpha = T / (RC + T)``,
        ``RC = 1 / (2 pi cutoff_hz)``, ``T = 1 / sample_rate_hz`` (the backward-Euler
        discretisation of the RC circuit).  Its gain at ``cutoff_hz`` is not -3 dB
        (at 25 Hz / 200 Hz it is -4.31 dB; its -3 dB point is at 19.0 Hz).

    Paper 000 eq. (21) prints 1 / (0.4424 z + 0.5576) for 25 Hz at 200 Hz; read as the
    stable single-tap filter (the printed form has its pole at z = -1.26), alpha =
    0.4424.  The ``"rc"`` design gives alpha = 0.4399, off by 2.5e-3 (0.440, not 0.442,
    to 3 decimals); only with RC rounded to 6.3 ms does it give 0.44248 (off by 7.8e-5;
    0.4424 truncated, 0.4425 rounded).  No other standard single-tap design comes
    near: matched / impulse-invariant 1 - exp(-w_c T) = 0.5441, prewarped RC 0.4531,
    exact -3 dB single tap 0.5266 (``tests/test_filters.py``).
    """
    fc, fs = _cutoff_and_rate(cutoff_hz, sample_rate_hz)
    if method == "bilinear":
        b, a = scipy.signal.butter(1, fc, btype="low", fs=fs)
    elif method == "rc":
        T = 1.0 / fs
        rc = 1.0 / (2.0 * math.pi * fc)
        alpha = T / (rc + T)
        b, a = np.array([alpha]), np.array([1.0, alpha - 1.0])
    else:
        raise ValueError(f"method: {method!r} must be 'bilinear' or 'rc'")
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def design_butterworth(
    cutoff_hz: float, sample_rate_hz: float, order: int = 2
) -> Coefficients:
    """Low-pass Butterworth ``(b, a)`` of ``order``: ``scipy.signal.butter`` (bilinear,
    prewarped), so the gain is exactly -3.01 dB at ``cutoff_hz``.

    At 40 Hz / 200 Hz, order 2, this is paper 000 eq. (21)'s H_BWF to 3 decimals:
    b = [0.2066, 0.4131, 0.2066], a = [1, -0.3695, 0.1958] against the printed
    [0.207, 0.413, 0.207], [1, -0.369, 0.196] (largest difference 5.3e-4, in a1,
    which rounds to -0.370: the paper truncated that one).
    """
    fc, fs = _cutoff_and_rate(cutoff_hz, sample_rate_hz)
    order = _positive_int("order", order)
    b, a = scipy.signal.butter(order, fc, btype="low", fs=fs)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


# --- the law ---------------------------------------------------------------------


class LinearFilter(Law):
    """H(z) = b / a on ``size`` channels: input ``u``, output ``y`` (both ``size``).

    State: the held input sample (size), then each channel's filter state (the
    ``scipy.signal.tf2ss`` realization, order states per channel).  The initial state is
    zero; ``steady_state(u0)`` is the state at rest on a constant input.

    A bad sample (NaN or infinity, a sensor dropout) is passed on, not filtered: the
    channel's output is NaN for that sample (its consumer sees the dropout) and its
    filter state skips it, so the filter resumes where it was on the next good sample.
    """

    def __init__(self, b: Sequence[float], a: Sequence[float], sample_rate_hz: float,
                 size: int = 1, name: str = "filter"):
        b, a = _coefficients(b, a)
        fs = _positive("sample_rate_hz", sample_rate_hz)
        self.size = _positive_int("size", size)
        self.name = name
        self.period = 1.0 / fs
        self.b, self.a = b, a
        with warnings.catch_warnings():
            # b[0] == 0 (a delay) makes tf2ss warn as it strips that zero; harmless here,
            # as b and a already have equal length.
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, D = scipy.signal.tf2ss(b, a)
        self.A, self.B, self.C, self.D = (np.asarray(M, float) for M in (A, B, C, D))
        self.order = self.A.shape[0]
        self.inputs = ports((INPUT_PORT, self.size))
        self.outputs = ports((OUTPUT_PORT, self.size))
        # Plain lists: the tick's scalar arithmetic reads them fastest.
        self._A, self._B = self.A.tolist(), self.B[:, 0].tolist()
        self._C, self._D = self.C[0].tolist(), float(self.D[0, 0])

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.size * (1 + self.order))

    def state_names(self) -> List[str]:
        return ([f"{self.name}.held_{c}" for c in range(self.size)]
                + [f"{self.name}.x{c}_{i}" for c in range(self.size) for i in range(self.order)])

    def update(self, x, u, t):
        n, m = self.size, self.order
        A, B = self._A, self._B
        out = list(u[INPUT_PORT])  # the new held sample
        for c in range(n):
            held = x[c]
            xc = x[n + m * c:n + m * (c + 1)]
            if not scalar.isfinite(held):  # a bad sample (NaN, inf): the filter skips it
                out.extend(xc)
                continue
            for i in range(m):
                s = A[i][0] * xc[0]
                for j in range(1, m):
                    s = s + A[i][j] * xc[j]
                out.append(s + B[i] * held)
        return scalar.vector(out)

    def output(self, x, u, t):
        n, m = self.size, self.order
        C, D = self._C, self._D
        y = []
        for c in range(n):
            xc = x[n + m * c:n + m * (c + 1)]
            s = C[0] * xc[0]
            for j in range(1, m):
                s = s + C[j] * xc[j]
            y.append(s + D * x[c])
        return (scalar.vector(y),)

    def steady_state(self, u0: Union[float, Sequence[float]]) -> np.ndarray:
        """The state at rest on the constant input ``u0`` (a scalar for every channel or
        one value per channel): x0 = (I - A)^-1 B u0 per channel, the hold at u0.  A
        constant input u0 then gives y0 = H(1) u0 from the first sample on."""
        u = np.asarray(u0, dtype=float).reshape(-1)
        if u.size == 1:
            u = np.full(self.size, u[0])
        if u.shape != (self.size,) or not np.all(np.isfinite(u)):
            raise ValueError(f"u0: {np.asarray(u0).tolist()!r} must be a scalar or "
                             f"{self.size} finite values")
        xs = [np.linalg.solve(np.eye(self.order) - self.A, self.B[:, 0] * uc) for uc in u]
        return np.concatenate([u] + xs)

    def internal_states(self) -> List[int]:
        return list(range(len(self.initial_state())))


def lowpass_first_order(cutoff_hz: float, sample_rate_hz: float, size: int = 1,
                        method: str = "bilinear", name: Optional[str] = None) -> LinearFilter:
    """``LinearFilter`` of ``design_lowpass_first_order(cutoff_hz, sample_rate_hz, method)``."""
    b, a = design_lowpass_first_order(cutoff_hz, sample_rate_hz, method)
    return LinearFilter(b, a, sample_rate_hz, size,
                        name or f"lowpass1_{method}_{float(cutoff_hz):g}Hz")


def butterworth(cutoff_hz: float, sample_rate_hz: float, size: int = 1, order: int = 2,
                name: Optional[str] = None) -> LinearFilter:
    """``LinearFilter`` of ``design_butterworth(cutoff_hz, sample_rate_hz, order)``."""
    b, a = design_butterworth(cutoff_hz, sample_rate_hz, order)
    return LinearFilter(b, a, sample_rate_hz, size, name or f"butterworth{order}_{float(cutoff_hz):g}Hz")
