"""The one run function: build a scenario, simulate it, log it, score it.

``run(scenario)`` is what ``cubli-drake simulate`` and every experiment call; it returns a
``SimulationResult`` (``cubli_drake.scenario.scoring``) whose ``summary()`` holds the
JSON keys of the command line.
"""

import math
import time

from pydrake.systems.framework import EventStatus

from .builder import DEFAULT_LOGS, ScenarioDiagram, build
from .progress import Progress
from .schema import Scenario
from .scoring import SimulationResult, score


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (or another ``KeyboardInterrupt``, the ``cause``) during ``advance``, at the
    simulated ``time``."""

    def __init__(self, time: float, cause: BaseException):
        super().__init__(f"interrupted at t = {time:.3f} s")
        self.time, self.cause = time, cause


def advance(sd: ScenarioDiagram, simulator, progress: bool = False, chunk: float = 1.0) -> None:
    """Advance ``simulator`` to the scenario's duration, ``chunk`` seconds at a time.
    ``progress``: a bar of the simulated time against the duration, with the realtime
    rate, on stderr when it is a terminal (``cubli_drake.scenario.progress``; updated
    by a simulator monitor, which only reads the time, so the steps are the same
    with and without it).  Ctrl-C raises ``RunInterrupted`` with the time reached."""
    s = sd.scenario
    steps = max(1, int(math.ceil(s.duration / chunk)))
    context = simulator.get_context()
    with Progress(s.duration, f"[simulate] {s.name}", simulated=True, quiet=not progress) as bar:
        if bar.enabled:
            def monitor(root_context):
                bar.set(root_context.get_time())
                return EventStatus.Succeeded()

            simulator.set_monitor(monitor)
        try:
            for k in range(1, steps + 1):
                try:
                    simulator.AdvanceTo(min(s.duration, k * s.duration / steps))
                except RunInterrupted:
                    raise
                except KeyboardInterrupt as e:
                    raise RunInterrupted(context.get_time(), e) from None
                bar.set(context.get_time())
        finally:
            if bar.enabled:
                simulator.clear_monitor()


def run(s: Scenario, meshcat=None, progress: bool = False, form: str = "board",
        logs=DEFAULT_LOGS) -> SimulationResult:
    """Build, initialize and run the scenario (``form``: ``board`` or ``laws``,
    ``cubli_drake.systems``); ``progress``: a bar on stderr if it is a terminal; ``logs``: the signals logged
    (``cubli_drake.scenario.builder``)."""
    sd = build(s, meshcat, form=form, logs=logs)
    return run_diagram(sd, meshcat=meshcat, progress=progress)


def run_diagram(sd: ScenarioDiagram, meshcat=None, progress: bool = False) -> SimulationResult:
    """Run a diagram ``build`` made, from its initial state, and score it."""
    simulator = sd.simulator(initialize=False)
    if meshcat is not None:
        meshcat.StartRecording()
    simulator.Initialize()
    start = time.perf_counter()
    advance(sd, simulator, progress)
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    return score(sd, simulator.get_context(), wall)
