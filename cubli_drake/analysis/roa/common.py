"""What the certificate and the empirical sweep share: the scenario argument, progress
lines on stderr, JSON-ready floats."""

import math
import sys

from ...scenario.schema import Scenario, load_scenario


def as_scenario(scenario) -> Scenario:
    """``scenario`` itself, or the Scenario read from the YAML file at that path."""
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def report(progress: bool, text: str) -> None:
    if progress:
        print(f"[roa] {text}", file=sys.stderr, flush=True)


def finite(x):
    """x as a float, or None when it is not finite (JSON has no inf)."""
    return float(x) if math.isfinite(x) else None
