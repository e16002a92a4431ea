"""The random-phase multisine of paper 001 eq. (25), sampled at the controller rate."""

import math
from dataclasses import dataclass

import numpy as np

from .errors import SysidError

# The paper's experiment (paper 001 section IV): a 0.1 Hz grid from 0.1 to 5 Hz.
PAPER_F_MIN_HZ = 0.1
PAPER_F_MAX_HZ = 5.0
DEFAULT_PERIOD_S = 10.0  # 1 / 0.1 Hz grid
# Per-line amplitude [A] of the flat multisine: 50 lines of 0.1 A give an rms excitation
# of 0.5 A; with the controller's share the current peaks near 2 A, 40 % of the ETH cube's
# 5 A limit, the tilt stays within about 0.7 deg (sin(theta) = theta to 3e-5) and the
# median SNR of G_2 is ~45 dB (paper: > 15 dB).
DEFAULT_AMPLITUDE_A = 0.1


@dataclass
class Multisine:
    """One realization of the random-phase multisine of eq. (25), sampled.

    ``r[k] = sum_l A_l sin(2 pi l k / N + psi_l)``, k = 0..N-1 one period, for the DFT
    lines ``lines`` (frequency ``l / (N T)``).  Periodic in N samples exactly, so a DFT
    over whole periods has no leakage.
    """

    sample_time: float  # T [s]
    samples_per_period: int  # N
    lines: np.ndarray  # excited DFT lines (ints)
    amplitudes: np.ndarray  # A_l
    phases: np.ndarray  # psi_l in [0, 2 pi)
    dc: float = 0.0  # A_0: a constant added to the sum (run_sysid's dc_offset)

    @property
    def period(self) -> float:
        return self.samples_per_period * self.sample_time

    @property
    def freqs_hz(self) -> np.ndarray:
        return self.lines / self.period

    def signal(self, periods: int = 1) -> np.ndarray:
        N = self.samples_per_period
        k = np.arange(N * int(periods)) % N  # exactly periodic, also in floating point
        arg = 2 * np.pi * np.outer(k, self.lines) / N + self.phases
        return np.sin(arg) @ self.amplitudes + self.dc

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.sum(self.amplitudes ** 2) / 2))


def random_phase_multisine(
    f_min: float = PAPER_F_MIN_HZ,
    f_max: float = PAPER_F_MAX_HZ,
    period: float = DEFAULT_PERIOD_S,
    sample_time: float = 0.005,
    amplitude: float = DEFAULT_AMPLITUDE_A,
    rng: "np.random.Generator | int | None" = None,
    dc: float = 0.0,
) -> Multisine:
    """A flat random-phase multisine: every line of the 1/period grid in [f_min, f_max]
    with amplitude ``amplitude``, phases uniform in [0, 2 pi) from ``rng``; plus ``dc``."""
    if not (period > 0 and sample_time > 0):
        raise SysidError(f"period {period!r} and sample_time {sample_time!r} must be > 0")
    N = int(round(period / sample_time))
    if abs(N * sample_time - period) > 1e-9 * period:
        raise SysidError(f"period {period} s is not a whole number of samples of {sample_time} s")
    lo = int(math.ceil(f_min * period - 1e-9))
    hi = int(math.floor(f_max * period + 1e-9))
    lo = max(lo, 1)
    if hi < lo or hi >= N / 2:
        raise SysidError(f"no excited line: f_min {f_min} Hz, f_max {f_max} Hz, grid {1 / period} Hz, "
                         f"Nyquist {0.5 / sample_time} Hz")
    if not amplitude > 0:
        raise SysidError(f"amplitude {amplitude!r} must be > 0")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lines = np.arange(lo, hi + 1)
    return Multisine(sample_time, N, lines, np.full(len(lines), float(amplitude)),
                     rng.uniform(0.0, 2 * np.pi, len(lines)), float(dc))
