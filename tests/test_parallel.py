"""Parallel sweeps: local process pool and a Dask LocalCluster give the same answers as a
serial run, in job order; a bad scheduler address is a named error.  The progress bar:
tests/test_progress.py."""

import math

import pytest

from cubli_drake.experiments.sweep import RPM, jump_threshold
from cubli_drake.scenario import parallel
from cubli_drake.scenario.parallel import JobRunner, ParallelError, run_parallel


def test_local_pool_keeps_job_order():
    jobs = list(range(12, 0, -1))
    assert run_parallel(math.factorial, jobs, processes=2) == [math.factorial(j) for j in jobs]


def test_processes_must_be_positive():
    with pytest.raises(ValueError, match="processes must be a positive integer, got 0"):
        JobRunner(processes=0)


def test_dask_local_cluster_runs_the_same_sweep_as_the_local_pool():
    """The jump-threshold sweep on a 2-worker Dask LocalCluster (processes, like remote
    machines) against the same sweep on the local pool: identical runs and threshold."""
    distributed = pytest.importorskip("dask.distributed")
    w0 = 280.0  # rad/s; brackets the threshold, 275.6 rad/s (2631 rpm), for cube1d
    speeds = [0.9 * w0, 1.0 * w0, 1.1 * w0]
    local = jump_threshold("cube1d", "ideal", speeds=speeds, processes=2, bisections=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = jump_threshold("cube1d", "ideal", speeds=speeds, bisections=2,
                                scheduler=cluster.scheduler_address)
    assert [r.speed for r in remote.runs] == [r.speed for r in local.runs]
    assert [r.max_tilt for r in remote.runs] == pytest.approx([r.max_tilt for r in local.runs], abs=1e-12)
    assert remote.threshold == pytest.approx(local.threshold, rel=1e-12)
    # The sweep brackets eq. (23) to within the ideal brake's known offset (+0.99 %: the
    # losses, test_jump.py).
    assert 1.0 < remote.threshold / remote.closed_form < 1.02, remote.threshold * RPM


def test_unreachable_scheduler_is_a_named_error(monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr(parallel, "SCHEDULER_TIMEOUT_S", 1.0)
    with pytest.raises(ParallelError, match="tcp://127.0.0.1:9"):
        with JobRunner(scheduler="tcp://127.0.0.1:9"):
            pass


def _blas_threads(_):
    import os

    return os.environ.get("OPENBLAS_NUM_THREADS")


def test_workers_get_one_blas_thread_and_the_parent_environment_is_untouched(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    with JobRunner(processes=2) as runner:
        assert runner.map(_blas_threads, range(4)) == ["1"] * 4
    import os

    assert "OPENBLAS_NUM_THREADS" not in os.environ


def test_refinement_ends_and_brackets_a_step_threshold(monkeypatch):
    """A fake brake test whose cube gets up from exactly 287.12 rad/s: the k-section ends
    even when 2^-bisections is below the speeds' float spacing, and brackets it."""
    from cubli_drake.experiments import sweep

    def fake(robot, brake, speed, duration=1.5):
        return sweep.JumpRun(speed=speed, max_tilt=0.1 if speed >= 287.12 else -0.3,
                             reached_upright=speed >= 287.12)

    monkeypatch.setattr(sweep, "jump_once", fake)
    for bisections in (8, 60):
        r = jump_threshold("cube1d", "ideal", speeds=[250.0, 300.0], processes=1, bisections=bisections)
        lo, hi = r.bracket
        assert lo < 287.12 <= hi
        assert hi - lo <= max(50.0 / 2**bisections, 1e-12 * hi) * 1.01
        assert len(r.runs) < 2 + bisections + 3


def _fails_on_zero(x):
    if x == 0:
        raise ValueError("job 0 failed")
    return x


def test_a_failing_job_raises_its_own_error():
    with pytest.raises(ValueError, match="job 0 failed"):
        run_parallel(_fails_on_zero, [0, 1, 2, 3], processes=2)
