"""Progress bars on stderr: one line that redraws, with the rate and the time left.

The one home of the progress display: the run (``cubli_drake.scenario.run``: simulated
time against the duration, with the realtime rate) and the job runner
(``cubli_drake.scenario.parallel``: runs done of the total, so every sweep, sysid and the
region of attraction get it) both draw through ``Progress``.

A bar is drawn only when its stream (stderr by default) is a terminal and it is not
``quiet``; otherwise nothing is written at all (a log, a pipe, a test's capture, ``--json``
read by a script).  The drawing is tqdm's.
"""

import os
import sys
from typing import Optional, TextIO

# Where the terminal does not tell its size (a bare pty says 0 x 0, and tqdm then draws
# nothing): columns and lines.
FALLBACK_SIZE = (100, 24)

# tqdm's fields: the label, the percentage, the bar, done/total, elapsed<left, the rate.
JOBS_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}, {rate_fmt}]"
SIM_FORMAT = ("{desc}: {percentage:3.0f}%|{bar}| t = {n:.2f}/{total:.2f} s "
              "[{elapsed}<{remaining}, {rate_noinv_fmt} realtime]")


def is_terminal(stream: Optional[TextIO]) -> bool:
    """Whether ``stream`` is a terminal (False for a closed stream or one without
    ``isatty``)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def terminal_size(stream: TextIO):
    """``stream``'s terminal size (columns, lines), 0 where it does not tell."""
    try:
        size = os.get_terminal_size(stream.fileno())
        return size.columns, size.lines
    except (AttributeError, ValueError, OSError):
        return 0, 0


class Progress:
    """A bar of ``total`` units on ``stream`` (default: ``sys.stderr`` now), drawn only on
    a terminal and not ``quiet`` (``enabled``); otherwise every method does nothing.

    ``simulated=True``: the units are simulated seconds (``set`` the time reached), the
    rate is simulated seconds per wall-clock second, i.e. the realtime factor.  Else
    the units are ``unit`` (runs, jobs) counted with ``update``.  Use it as a context
    manager, or ``close`` it: the finished bar stays as one line.
    """

    def __init__(self, total: float, label: str, unit: str = "runs", simulated: bool = False,
                 stream: Optional[TextIO] = None, quiet: bool = False):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = not quiet and is_terminal(self.stream)
        self.total = total
        self._bar = None
        if self.enabled:
            from tqdm import tqdm

            # Follow the terminal's size; a fixed one where it says 0.
            cols, lines = terminal_size(self.stream)
            known = cols > 0 and lines > 0
            self._bar = tqdm(total=total, desc=label, unit="s" if simulated else unit,
                             file=self.stream, dynamic_ncols=known,
                             ncols=None if known else FALLBACK_SIZE[0],
                             nrows=None if known else FALLBACK_SIZE[1], leave=True,
                             bar_format=SIM_FORMAT if simulated else JOBS_FORMAT)

    def update(self, n: float = 1) -> None:
        """``n`` more units done."""
        if self._bar is not None:
            self._bar.update(n)

    def set(self, done: float) -> None:
        """``done`` units done in all (the simulated time reached); redrawn at most every
        tenth of a second, and at the end."""
        if self._bar is not None:
            done = min(float(done), float(self.total))
            if done > self._bar.n:
                self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
