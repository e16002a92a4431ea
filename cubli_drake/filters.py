"""Discrete-time signal filters (low-pass, Butterworth) as Drake systems.

Paper 000 (Liao et al. 2020, section 3.4, eq. 21) filters the accelerometer with a
first-order low pass (25 Hz cut-off) and the gyro with a second-order Butterworth
(40 Hz cut-off), both sampled at 200 Hz.  This module designs such filters from a
cut-off frequency and a sample rate with ``scipy.signal`` and turns a transfer function
into a Drake system that filters ``size`` channels independently.

Units: frequencies are in Hz at this API's edge (``cutoff_hz``, ``sample_rate_hz``), as
filters are specified; the Drake systems run in seconds (sample period ``1 /
sample_rate_hz``).  Coefficients ``(b, a)`` are in ``scipy.signal`` convention, in
powers of z^-1 with ``a[0] == 1``:
``a[0] y[k] + a[1] y[k-1] + ... = b[0] u[k] + b[1] u[k-1] + ...``, as in
``scipy.signal.lfilter``; b and a may differ in length.

Usage::

    builder = DiagramBuilder()
    gyro_filter = builder.AddSystem(make_butterworth(40.0, 200.0, size=3))
    builder.Connect(gyro.get_output_port(), gyro_filter.get_input_port())  # port "u"
    ...
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_steady_state(gyro_filter, context, u0=[0.0, 0.0, 0.0])

Timing (Drake's discrete-event semantics, checked in ``tests/test_filters.py``): with
the default ``hold_input=True``, at the event at t_k = k T the ``ZeroOrderHold`` takes
u[k] = u(t_k) while the ``LinearSystem``, reading the previously held u[k-1], steps to
x[k] = A x[k-1] + B u[k-1].  So x[k+1] = A x[k] + B u[k] and y[k] = C x[k] + D u[k]
(state update and feed-through from the same samples, as in ``scipy.signal.lfilter``),
and y[k] is held from just after t_k up to and including t_(k+1).  A
``VectorLogSink`` or a discrete consumer with period T therefore sees y[k] at t_(k+1):
one sample period of delay, as with any discrete Drake block.  With
``hold_input=False`` there is no hold: at t_k (before that event's update) the output
is exactly ``C x[k] + D u(t_k)`` = y[k] with no delay, but between samples it follows
``u(t)`` through D.
"""

from __future__ import annotations

import math
import warnings
from numbers import Integral
from typing import Optional, Sequence, Tuple, Union

import numpy as np
import scipy.signal
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem, ZeroOrderHold

Coefficients = Tuple[np.ndarray, np.ndarray]

INPUT_PORT = "u"
OUTPUT_PORT = "y"
_HOLD_NAME = "zoh"
_LTI_NAME = "lti"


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


# --- Drake systems ----------------------------------------------------------------


def make_filter(
    b: Sequence[float],
    a: Sequence[float],
    sample_rate_hz: float,
    size: int = 1,
    name: str = "filter",
    hold_input: bool = True,
) -> Diagram:
    """A Drake ``Diagram`` filtering ``size`` channels independently with H(z) = b / a.

    The transfer function becomes state space with ``scipy.signal.tf2ss`` and then one
    block-diagonal discrete ``LinearSystem`` (period ``1 / sample_rate_hz`` s; states
    of channel i are contiguous).  With ``hold_input`` a ``ZeroOrderHold`` of the same
    period precedes it, so that the state update and the feed-through D see the same
    sample (see the module docstring for the timing).  Ports: input ``"u"``, output
    ``"y"``, both of ``size``.  The initial state is zero; use ``set_steady_state`` to
    start at rest on a constant input.
    """
    b, a = _coefficients(b, a)
    fs = _positive("sample_rate_hz", sample_rate_hz)
    size = _positive_int("size", size)
    period = 1.0 / fs
    with warnings.catch_warnings():
        # b[0] == 0 (a delay) makes tf2ss warn as it strips that zero; harmless here,
        # as b and a already have equal length.
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        A, B, C, D = scipy.signal.tf2ss(b, a)
    eye = np.eye(size)
    lti = LinearSystem(
        np.kron(eye, A), np.kron(eye, B), np.kron(eye, C), np.kron(eye, D), period
    )
    lti.set_name(_LTI_NAME)

    builder = DiagramBuilder()
    builder.AddSystem(lti)
    if hold_input:
        hold = builder.AddSystem(ZeroOrderHold(period, size))
        hold.set_name(_HOLD_NAME)
        builder.Connect(hold.get_output_port(), lti.get_input_port())
        builder.ExportInput(hold.get_input_port(), INPUT_PORT)
    else:
        builder.ExportInput(lti.get_input_port(), INPUT_PORT)
    builder.ExportOutput(lti.get_output_port(), OUTPUT_PORT)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def make_lowpass_first_order(
    cutoff_hz: float,
    sample_rate_hz: float,
    size: int = 1,
    method: str = "bilinear",
    name: Optional[str] = None,
    hold_input: bool = True,
) -> Diagram:
    """``make_filter`` of ``design_lowpass_first_order(cutoff_hz, sample_rate_hz, method)``."""
    b, a = design_lowpass_first_order(cutoff_hz, sample_rate_hz, method)
    if name is None:
        name = f"lowpass1_{method}_{float(cutoff_hz):g}Hz"
    return make_filter(b, a, sample_rate_hz, size, name, hold_input)


def make_butterworth(
    cutoff_hz: float,
    sample_rate_hz: float,
    size: int = 1,
    order: int = 2,
    name: Optional[str] = None,
    hold_input: bool = True,
) -> Diagram:
    """``make_filter`` of ``design_butterworth(cutoff_hz, sample_rate_hz, order)``."""
    b, a = design_butterworth(cutoff_hz, sample_rate_hz, order)
    if name is None:
        name = f"butterworth{order}_{float(cutoff_hz):g}Hz"
    return make_filter(b, a, sample_rate_hz, size, name, hold_input)


def set_steady_state(
    filter_diagram: Diagram, context: Context, u0: Union[float, Sequence[float]]
) -> np.ndarray:
    """Put a filter made here at rest on the constant input ``u0``; returns y0 = H(1) u0.

    ``context`` is the filter's own context or the root context of a diagram that
    contains it.  ``u0`` is a scalar (all channels) or one value per channel.  The
    state becomes x0 = (I - A)^-1 B u0 and the hold (if any) holds u0, so a constant
    input u0 gives the constant output y0 from the first sample on, with no start-up
    transient from zero.
    """
    try:
        filter_diagram.ValidateContext(context)
        my_context = context
    except RuntimeError:
        my_context = filter_diagram.GetMyMutableContextFromRoot(context)
    lti = filter_diagram.GetSubsystemByName(_LTI_NAME)
    A, B, C, D = lti.A(), lti.B(), lti.C(), lti.D()
    size = B.shape[1]
    u = np.asarray(u0, dtype=float).reshape(-1)
    if u.size == 1:
        u = np.full(size, u[0])
    if u.shape != (size,) or not np.all(np.isfinite(u)):
        raise ValueError(f"u0: {np.asarray(u0).tolist()!r} must be a scalar or {size} finite values")
    x0 = np.linalg.solve(np.eye(A.shape[0]) - A, B @ u)
    filter_diagram.GetMutableSubsystemContext(lti, my_context).SetDiscreteState(x0)
    if filter_diagram.HasSubsystemNamed(_HOLD_NAME):
        hold = filter_diagram.GetSubsystemByName(_HOLD_NAME)
        hold.SetVectorState(filter_diagram.GetMutableSubsystemContext(hold, my_context), u)
    return C @ x0 + D @ u
