"""An excitation added to the controller's command: paper 001 section IV's multisine.

The system identification drives the motor with ``tau_cmd + K_m r`` (Fig. 7): ``r`` is a
current [A], a periodic table of samples held over controller periods.
"""

from typing import List

import numpy as np

from ..model import scalar
from .base import Law, check_positive, ports


class TableExcitation(Law):
    """``command = torque + gain * r[k]`` on wheel ``wheel``, r held over each period.

    ``samples``: one period of the excitation without its DC part (repeated from tick
    ``start`` on); ``dc``: a constant added from tick ``dc_start`` on.  Zero before.
    Input ``torque`` (the controller's, n); outputs ``command`` (n) and ``reference`` (1,
    r itself).  State: the held excitation torque (n).
    """

    feedthrough = frozenset({"command"})

    def __init__(self, samples, dc: float, start: float, dc_start: float, num_wheels: int,
                 wheel: int, gain: float, period: float, name: str = "excitation"):
        self.name = name
        self.period = check_positive(name, "period", period)
        self.samples = np.asarray(samples, float)
        self.dc, self.gain = float(dc), float(gain)
        self.k0 = int(round(start / period))
        self.k_dc = int(round(dc_start / period))
        self.num_wheels, self.wheel = int(num_wheels), int(wheel)
        n = self.num_wheels
        self.inputs = ports(("torque", n))
        self.outputs = ports(("command", n), ("reference", 1))

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.num_wheels)

    def internal_states(self) -> List[int]:
        return []

    def update(self, x, u, t):
        k = int(round(scalar.value(t) / self.period))
        v = np.zeros(self.num_wheels)
        if k >= self.k_dc:
            v[self.wheel] += self.gain * self.dc
        if k >= self.k0:
            v[self.wheel] += self.gain * self.samples[(k - self.k0) % len(self.samples)]
        return v

    def output(self, x, u, t):
        return u["torque"] + x, x[self.wheel:self.wheel + 1] / self.gain
