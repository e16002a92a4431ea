"""Progress bars (cubli_drake.scenario.progress): drawn on stderr only when it is a
terminal and not --quiet, as one redrawn line that ends at 100 % with the run's total;
nothing at all otherwise."""

import contextlib
import io
import math

from cubli_drake.cli import main
from cubli_drake.scenario.parallel import JobRunner
from cubli_drake.scenario.progress import Progress
from cubli_drake.scenario.run import run
from cubli_drake.scenario.schema import diagrams_dir, load_scenario

EDGE = diagrams_dir() / "cube1d_edge_lqr.yaml"


class FakeTerminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self):
        return True


def _last_frame(text: str) -> str:
    """What the terminal shows last: the text after the last carriage return."""
    return text.replace("\n", "").rsplit("\r", 1)[-1]


def test_no_terminal_no_output():
    stream = io.StringIO()
    bar = Progress(10, "jobs", stream=stream)
    for _ in range(10):
        bar.update()
    bar.close()
    assert not bar.enabled and stream.getvalue() == ""


def test_simulate_draws_simulated_time_to_the_duration_on_a_terminal():
    s = load_scenario(EDGE, ["duration=0.3"])
    tty = FakeTerminal()
    with contextlib.redirect_stderr(tty):
        run(s, progress=True)
    text = tty.getvalue()
    assert "\r" in text and text.endswith("\n")
    final = _last_frame(text)
    assert "100%" in final and "t = 0.30/0.30 s" in final and "realtime" in final, final
    assert "[simulate] cube1d_edge_lqr" in final


def test_simulate_without_a_terminal_prints_nothing():
    s = load_scenario(EDGE, ["duration=0.3"])
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        run(s, progress=True)
    assert err.getvalue() == ""


def test_job_runner_counts_runs_to_the_total():
    jobs = list(range(1, 8))
    tty = FakeTerminal()
    with contextlib.redirect_stderr(tty), JobRunner(processes=1, progress=True) as runner:
        assert runner.map(math.factorial, jobs, label="factorials") == [math.factorial(j) for j in jobs]
    final = _last_frame(tty.getvalue())
    assert final.startswith("factorials: 100%") and "7/7 runs" in final, final
    quiet = FakeTerminal()
    with contextlib.redirect_stderr(quiet), JobRunner(processes=1, progress=False) as runner:
        runner.map(math.factorial, jobs)
    assert quiet.getvalue() == ""


def _cli_stderr(argv, stream):
    with contextlib.redirect_stderr(stream), contextlib.redirect_stdout(io.StringIO()):
        assert main(argv) == 0
    return stream.getvalue()


def test_quiet_silences_simulate_on_a_terminal():
    argv = ["simulate", str(EDGE), "--duration", "0.2"]
    shown = _cli_stderr(argv, FakeTerminal())
    assert "100%" in _last_frame(shown) and "t = 0.20/0.20 s" in shown
    assert _cli_stderr(argv + ["--quiet"], FakeTerminal()) == ""


def test_quiet_reaches_sweep_sysid_and_robustness(monkeypatch):
    """``--quiet`` turns the sweep's, sysid's and robustness's bars off (their runs are
    minutes long, so the commands' own functions are replaced by ones that record the flag)."""
    import cubli_drake.analysis.sysid as sysid
    import cubli_drake.experiments.robustness as robustness
    import cubli_drake.experiments.sweep as sweep

    seen = {}

    class Stop(RuntimeError):
        pass

    def fake(name):
        def f(*args, progress=None, **kwargs):
            seen[name] = progress
            raise Stop("recorded")
        return f

    monkeypatch.setattr(sweep, "jump_threshold", fake("sweep"))
    monkeypatch.setattr(sysid, "run_sysid", fake("sysid"))
    monkeypatch.setattr(robustness, "robustness", fake("robustness"))
    for quiet in (False, True):
        extra = ["--quiet"] if quiet else []
        with contextlib.redirect_stderr(io.StringIO()):
            main(["sweep", "jump-threshold", *extra])
            main(["sysid", "cubli_eth_edge_sysid", "--quick", *extra])
            main(["robustness", "cube1d_edge_lqr", *extra])
        assert seen == {"sweep": not quiet, "sysid": not quiet, "robustness": not quiet}


def test_a_terminal_that_does_not_tell_its_size_still_gets_the_bar():
    """A fresh pseudo-terminal says 0 x 0 (a CI runner's, a container's); tqdm alone
    then draws an empty line."""
    pty = __import__("pytest").importorskip("pty")
    import os

    master, slave = pty.openpty()
    with os.fdopen(slave, "w") as stream:
        assert os.get_terminal_size(slave).columns == 0
        with Progress(3, "runs on a pty", stream=stream) as bar:
            for _ in range(3):
                bar.update()
    data = b""
    while True:  # everything written, until the closed slave ends the stream
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        data += chunk
    os.close(master)
    text = data.decode()
    assert "runs on a pty: 100%" in text and "3/3 runs" in text, repr(text)
