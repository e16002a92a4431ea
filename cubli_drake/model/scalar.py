"""Scalar-generic arithmetic: the same law code runs on floats and on Drake's AutoDiffXd.

Every law in ``cubli_drake.laws`` is written with plain Python operators, numpy array
operations and the functions here.  On floats (and float64 arrays) each function is the
one the numerics were validated with (``math`` for scalars, numpy for arrays), so a law
gives bit-identical results whatever wraps it.  On ``AutoDiffXd`` scalars (numpy arrays
of ``dtype=object``, as Drake's scalar conversion hands them to a Python system) each
function uses the AutoDiffXd method of the same name, so ``Linearize`` and
``cubli_drake.analysis`` differentiate the very code that runs.

Rounding and comparisons act on the value: ``floor`` and ``round_half_even`` of an
AutoDiffXd have zero derivative (a quantizer is piecewise constant), and a branch on
``x > 0.5`` takes the branch of the value (Drake's AutoDiffXd comparisons do the same).
"""

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd

__all__ = [
    "AutoDiffXd", "is_autodiff", "value", "values", "sqrt", "atan2", "sin", "cos", "acos",
    "tanh", "copysign", "isfinite", "all_finite", "floor", "round_half_even", "to_autodiff", "zeros_like",
    "vector",
]


def is_autodiff(x) -> bool:
    """Whether ``x`` (a scalar or an array) holds AutoDiffXd values."""
    if isinstance(x, np.ndarray):
        return x.dtype == object
    return isinstance(x, AutoDiffXd)


def value(x) -> float:
    """The float value of a float or an AutoDiffXd."""
    return x.value() if isinstance(x, AutoDiffXd) else float(x)


def values(a) -> np.ndarray:
    """The float values of an array of floats or AutoDiffXd."""
    a = np.asarray(a)
    if a.dtype == object:
        return np.array([value(v) for v in a.ravel()], float).reshape(a.shape)
    return a.astype(float, copy=False)


def sqrt(x):
    return x.sqrt() if isinstance(x, AutoDiffXd) else math.sqrt(x)


def atan2(y, x):
    if isinstance(y, AutoDiffXd) or isinstance(x, AutoDiffXd):
        if not isinstance(y, AutoDiffXd):
            y = AutoDiffXd(float(y))
        return y.atan2(x)
    return math.atan2(y, x)


def sin(x):
    return x.sin() if isinstance(x, AutoDiffXd) else math.sin(x)


def cos(x):
    return x.cos() if isinstance(x, AutoDiffXd) else math.cos(x)


def acos(x):
    return x.acos() if isinstance(x, AutoDiffXd) else math.acos(x)


def tanh(a):
    """Elementwise tanh (numpy's on floats, the AutoDiffXd method on objects)."""
    a = np.asarray(a)
    if a.dtype == object:
        return np.array([v.tanh() if isinstance(v, AutoDiffXd) else math.tanh(v) for v in a.ravel()],
                        dtype=object).reshape(a.shape)
    return np.tanh(a)


def copysign(magnitude: float, x) -> float:
    """``math.copysign`` on the value of ``x``."""
    return math.copysign(magnitude, value(x))


def isfinite(x) -> bool:
    return math.isfinite(value(x))


def all_finite(*arrays) -> bool:
    """True when every entry of every array is finite (on the values)."""
    for a in arrays:
        if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 1:
            if not all(map(math.isfinite, a.tolist())):  # cheapest on small vectors
                return False
            continue
        a = np.asarray(a)
        if a.dtype == object:
            if not all(math.isfinite(value(v)) for v in a.ravel()):
                return False
        elif not np.all(np.isfinite(a)):
            return False
    return True


def floor(a):
    """Elementwise floor; on AutoDiffXd the value's, with zero derivative."""
    a = np.asarray(a)
    if a.dtype == object:
        return np.array([AutoDiffXd(math.floor(value(v))) for v in a.ravel()],
                        dtype=object).reshape(a.shape)
    return np.floor(a)


def round_half_even(a):
    """Elementwise rounding to the nearest integer, ties to even (numpy's ``np.round``)."""
    a = np.asarray(a)
    if a.dtype == object:
        return np.array([AutoDiffXd(float(np.round(value(v)))) for v in a.ravel()],
                        dtype=object).reshape(a.shape)
    return np.round(a)


def to_autodiff(a) -> np.ndarray:
    """An array whose every entry is an AutoDiffXd (floats get zero derivatives).  Drake's
    functions on AutoDiffXd arrays need this: a plain float inside a dtype=object array
    handed to them is undefined behaviour."""
    a = np.asarray(a, dtype=object)
    return np.array([v if isinstance(v, AutoDiffXd) else AutoDiffXd(float(v)) for v in a.ravel()],
                    dtype=object).reshape(a.shape)


def zeros_like(a, n: int = None):
    """Zeros of ``a``'s scalar kind (floats or AutoDiffXd), of length ``n`` (default a's)."""
    a = np.asarray(a)
    size = a.size if n is None else n
    if a.dtype == object:
        return np.array([AutoDiffXd(0.0) for _ in range(size)], dtype=object)
    return np.zeros(size)


def vector(items) -> np.ndarray:
    """A 1-D array of ``items``: float64 unless one of them is an AutoDiffXd."""
    items = list(items)
    if any(isinstance(v, AutoDiffXd) for v in items):
        return np.array(items, dtype=object)
    return np.array(items, dtype=float)
