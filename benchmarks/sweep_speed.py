"""Sweep throughput: a batch of short independent simulations on 1 and on 2 processes.

The batch: ``--runs`` (8) runs of diagrams/cube1d_edge_lqr.yaml, each released at a
different initial tilt (-7 .. +7 deg), each a full ``cubli_drake.scenario.run.run``
(the one builder, ``form="board"``; build, run, score) in a worker of
``concurrent.futures.ProcessPoolExecutor(max_workers=N)`` for N = 1 and 2.

Workers are started with the ``spawn`` method, as ``cubli_drake.scenario.parallel`` does
(a fork of Drake's threaded parent can deadlock).  The pool's start-up (spawning, importing pydrake
and the package in each worker) is timed apart, as ``startup_s``: ``runs_per_s`` is the
warm pool's throughput over the batch, ``cold_runs_per_s`` includes the start-up.
``speedup`` = runs_per_s(2) / runs_per_s(1) (ideal: the usable cores, at most 2 here);
``efficiency`` = speedup / N.  Each figure is the median of ``--repeats`` batches.

``machine_speedup`` is the same measurement for a pure-Python CPU-bound loop (no Drake,
no numpy, no I/O): what the machine itself gives to a second process.  Where it is well
below 2 the cores are not independent (hyper-threads, a shared or oversubscribed host),
and no code change reaches a 1.8x sweep speed-up; ``speedup_vs_machine`` is the sweep's
speed-up divided by it.

``package``: the same batches on the package's own
``cubli_drake.scenario.parallel.JobRunner`` (what the sweeps, the ROA and sysid use; it
sets one BLAS thread per worker).  The target is judged on it.

``blas1``: the same batches with OPENBLAS_NUM_THREADS, OMP_NUM_THREADS and
MKL_NUM_THREADS set to 1 in the workers.  numpy's bundled OpenBLAS starts a thread per
core that spins for a while after each call it parallelizes; ``helper_thread_cpu_s_per_run``
is the CPU time of a worker's threads other than the main one during a run.

``cpu_fraction`` is the workers' CPU time over their wall time
during the runs: well below 1 means the processes were waiting for a CPU (descheduled by
the host), not slowed by anything in the code.

    python benchmarks/sweep_speed.py [--json] [--quick] [--runs N] [--repeats N]
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Dict, List, Optional

import numpy as np

import _common as C

SCENARIO = "cube1d_edge_lqr"


def _worker_init(repo: str) -> None:
    import sys

    if repo not in sys.path:
        sys.path.insert(0, repo)
    import cubli_drake.scenario.run  # noqa: F401  (the import is part of the start-up)


def _ready(_) -> float:
    time.sleep(0.3)  # holds the worker so that every worker gets one
    return time.perf_counter()


def _ready_with_package(_) -> float:
    """``_ready`` after importing what a run imports (a 1-process JobRunner runs in this
    process, which has not imported it yet; a spawned worker has not either)."""
    import cubli_drake.scenario.run  # noqa: F401

    return _ready(_)


def _helper_thread_cpu() -> float:
    """CPU seconds of this process's threads other than the main one (e.g. OpenBLAS's)."""
    import os

    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    try:
        for tid in os.listdir("/proc/self/task"):
            if int(tid) == os.getpid():
                continue
            fields = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
    except OSError:
        return 0.0
    return total


def one_run(job) -> Dict[str, object]:
    path, tilt, duration = job
    from cubli_drake.scenario.run import run
    from cubli_drake.scenario.schema import load_scenario

    h0 = _helper_thread_cpu()
    t0, c0 = time.perf_counter(), time.process_time()
    s = load_scenario(path)
    s.initial.tilt_deg = float(tilt)
    if duration:
        s.duration = float(duration)
    r = run(s)
    return {"tilt_deg": tilt, "balanced": bool(r.summary()["balanced"]),
            "sim_wall_s": r.wall_time_s, "run_wall_s": time.perf_counter() - t0,
            "run_cpu_s": time.process_time() - c0, "helper_thread_cpu_s": _helper_thread_cpu() - h0}


def spin(n: int) -> float:
    """A pure-Python CPU-bound task (no Drake, no numpy): the machine's own scaling."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i * i
    return time.perf_counter() - t0


def cpu_baseline(workers: int, tasks: int, n: int = 3_000_000) -> float:
    """Tasks per second of ``spin`` on a warm spawn pool of ``workers`` processes."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        list(pool.map(_ready, range(workers)))
        t0 = time.perf_counter()
        list(pool.map(spin, [n] * tasks))
        return tasks / (time.perf_counter() - t0)


BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _batch_result(workers: int, t0: float, t1: float, t2: float, runs: List[dict]) -> Dict[str, object]:
    """A batch's figures from its times: pool created at t0, warm at t1, done at t2."""
    startup = t1 - t0 - 0.3  # the hold in _ready is not start-up
    wall = t2 - t1
    return {"workers": workers, "startup_s": startup, "batch_wall_s": wall,
            "runs_per_s": len(runs) / wall, "cold_runs_per_s": len(runs) / (wall + startup),
            "sum_run_wall_s": sum(r["run_wall_s"] for r in runs),
            "cpu_fraction": sum(r["run_cpu_s"] for r in runs) / sum(r["run_wall_s"] for r in runs),
            "helper_thread_cpu_s_per_run": sum(r["helper_thread_cpu_s"] for r in runs) / len(runs),
            "balanced": sum(r["balanced"] for r in runs), "runs": len(runs)}


def batch(workers: int, jobs, blas_threads: Optional[int] = None) -> Dict[str, object]:
    """One batch on a fresh pool; ``blas_threads`` sets the BLAS thread variables that the
    spawned workers inherit (numpy reads them when it is imported)."""
    import os

    ctx = multiprocessing.get_context("spawn")
    saved = {k: os.environ.get(k) for k in BLAS_VARS}
    if blas_threads is not None:
        os.environ.update({k: str(blas_threads) for k in BLAS_VARS})
    try:
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(str(C.REPO),)) as pool:
            list(pool.map(_ready, range(workers)))
            t1 = time.perf_counter()
            runs = list(pool.map(one_run, jobs))
            t2 = time.perf_counter()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return _batch_result(workers, t0, t1, t2, runs)


def batch_package(workers: int, jobs) -> Dict[str, object]:
    """One batch on the package's own ``cubli_drake.scenario.parallel.JobRunner`` (what the
    sweeps, the ROA and sysid use): spawn pool, one BLAS thread per worker."""
    from cubli_drake.scenario.parallel import JobRunner

    t0 = time.perf_counter()
    with JobRunner(processes=workers) as runner:
        runner.map(_ready_with_package, list(range(workers)))
        t1 = time.perf_counter()
        runs = runner.map(one_run, jobs)
        t2 = time.perf_counter()
    return _batch_result(workers, t0, t1, t2, runs)


def _summarize(bs: List[dict], cpu: List[float]) -> Dict[str, object]:
    return {
        "runs_per_s": C.spread([b["runs_per_s"] for b in bs]),
        "cold_runs_per_s": C.spread([b["cold_runs_per_s"] for b in bs]),
        "batch_wall_s": C.spread([b["batch_wall_s"] for b in bs]),
        "startup_s": C.spread([b["startup_s"] for b in bs]),
        "mean_run_wall_s": C.spread([b["sum_run_wall_s"] / b["runs"] for b in bs]),
        "cpu_fraction": C.spread([b["cpu_fraction"] for b in bs]),
        "helper_thread_cpu_s_per_run": C.spread([b["helper_thread_cpu_s_per_run"] for b in bs]),
        "balanced_runs": bs[-1]["balanced"],
        "cpu_baseline_tasks_per_s": C.spread(cpu) if cpu else None,
    }


def _speedup(out: Dict[str, dict], workers, base) -> Dict[str, dict]:
    sp = {}
    one = out[str(workers[0])]
    for w in workers[1:]:
        o = out[str(w)]
        rw, r1 = o["runs_per_s"]["median"], one["runs_per_s"]["median"]
        m = None
        if base:
            m = C.ratio(base[str(w)]["median"], base[str(workers[0])]["median"])
        sp[str(w)] = {"speedup": C.ratio(rw, r1), "efficiency": C.ratio(rw, r1 * w),
                      "cold_speedup": C.ratio(o["cold_runs_per_s"]["median"],
                                              one["cold_runs_per_s"]["median"]),
                      "machine_speedup": m,
                      "speedup_vs_machine": C.ratio(C.ratio(rw, r1), m)}
    return sp


def run(n_runs: int = 8, repeats: int = 3, duration: Optional[float] = None,
        worker_counts=(1, 2), blas_variant: bool = True) -> Dict[str, object]:
    path = str(C.DIAGRAMS / f"{SCENARIO}.yaml")
    tilts = [float(t) for t in np.linspace(-7.0, 7.0, n_runs)]
    jobs = [(path, t, duration) for t in tilts]
    variants = {"default": None}
    if blas_variant:
        variants["blas1"] = 1
    variants["package"] = "package"  # cubli_drake.scenario.parallel.JobRunner
    per = {v: {w: [] for w in worker_counts} for v in variants}
    cpu: Dict[int, List[float]] = {w: [] for w in worker_counts}
    t_all = time.perf_counter()
    for rep in range(repeats):
        for w in worker_counts:  # interleaved, so that drift hits all alike
            for v, threads in variants.items():
                b = batch_package(w, jobs) if threads == "package" else batch(w, jobs, threads)
                per[v][w].append(b)
                C.log(f"[sweep_speed] repeat {rep + 1}/{repeats}, {w} process(es), BLAS {v}: "
                      f"{b['runs_per_s']:.2f} runs/s (start-up {b['startup_s']:.2f} s, "
                      f"cpu/wall {b['cpu_fraction']:.2f}, helper threads "
                      f"{b['helper_thread_cpu_s_per_run']:.3f} s/run)")
            cpu[w].append(cpu_baseline(w, n_runs))
            C.log(f"[sweep_speed]   pure-Python baseline on {w} process(es): {cpu[w][-1]:.2f} tasks/s")
    base = {str(w): C.spread(cpu[w]) for w in worker_counts}
    out = {str(w): _summarize(per["default"][w], cpu[w]) for w in worker_counts}
    result = {"machine": C.machine_info(), "scenario": f"{SCENARIO}.yaml", "runs": n_runs,
              "tilts_deg": tilts, "duration_s": duration, "repeats": repeats,
              "start_method": "spawn", "workers": out,
              "speedup": _speedup(out, worker_counts, base),
              "cpu_baseline_tasks_per_s": base}
    if blas_variant:
        ob = {str(w): _summarize(per["blas1"][w], []) for w in worker_counts}
        result["blas1"] = {"env": {k: "1" for k in BLAS_VARS}, "workers": ob,
                           "speedup": _speedup(ob, worker_counts, base)}
    pk = {str(w): _summarize(per["package"][w], []) for w in worker_counts}
    result["package"] = {"runner": "cubli_drake.scenario.parallel.JobRunner", "workers": pk,
                         "speedup": _speedup(pk, worker_counts, base)}
    result["benchmark_wall_s"] = time.perf_counter() - t_all
    return result


def print_table(result: dict, file=None) -> None:
    m = result["machine"]
    dur = result["duration_s"]
    print(f"Sweep throughput: {result['runs']} runs of {result['scenario']}"
          f"{'' if dur is None else f' ({dur:g} s each)'}, median of {result['repeats']} batches, "
          f"spawn start; python {m['python']}, drake {m['drake']}, {m['usable_cores']} usable cores",
          file=file)
    rows = []
    variants = [("default", result["workers"], result["speedup"])]
    if "blas1" in result:
        variants.append(("BLAS 1 thread", result["blas1"]["workers"], result["blas1"]["speedup"]))
    if "package" in result:
        variants.append(("JobRunner", result["package"]["workers"], result["package"]["speedup"]))
    for label, workers, speedup in variants:
        for w, r in workers.items():
            sp = speedup.get(w, {})
            rows.append([f"{w} ({label})", C.fmt(r["runs_per_s"]["median"], 2),
                         C.fmt(r["runs_per_s"]["spread_pct"], 0),
                         C.fmt(r["mean_run_wall_s"]["median"], 3),
                         C.fmt(r["cpu_fraction"]["median"], 2),
                         C.fmt(r["helper_thread_cpu_s_per_run"]["median"], 3),
                         C.fmt(r["startup_s"]["median"], 2),
                         C.fmt(sp.get("speedup"), 2) if sp else "1.00",
                         C.fmt(sp.get("cold_speedup"), 2) if sp else "1.00",
                         f"{r['balanced_runs']}/{result['runs']}"])
    C.table(["processes", "runs/s", "spread %", "s per run (in worker)", "cpu/wall",
             "helper-thread cpu s/run", "start-up s", "speed-up", "cold speed-up", "balanced"],
            rows, file=file)
    b = result.get("cpu_baseline_tasks_per_s") or {}
    sp = result["speedup"].get("2", {})
    if b:
        print("pure-Python CPU baseline (no Drake): " + ", ".join(
            f"{w} process(es) {C.fmt(v['median'], 2)} tasks/s" for w, v in b.items())
            + f"; the machine's own 2-process speed-up {C.fmt(sp.get('machine_speedup'), 2)}x",
            file=file)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="4 runs of 3 s, 2 repeats")
    ap.add_argument("--runs", type=int, default=None, help="runs per batch (default 8)")
    ap.add_argument("--repeats", type=int, default=None, help="batches per figure (default 3)")
    ap.add_argument("--duration", type=float, default=None, help="simulated s per run (default: the file's)")
    ap.add_argument("--no-blas-variant", action="store_true",
                    help="skip the batches with the BLAS thread variables set to 1")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    n = a.runs or (4 if a.quick else 8)
    repeats = a.repeats or (2 if a.quick else 3)
    duration = a.duration if a.duration is not None else (3.0 if a.quick else None)
    result = run(n, repeats, duration, blas_variant=not a.no_blas_variant)
    result["quick"] = a.quick
    C.emit(result, a.json, print_table, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
