"""The job back ends timed side by side: ``python -m zipdpl bench cluster``. Plumbing.

    python -m zipdpl bench cluster               # start time and per-job overhead (a minute)
    python -m zipdpl bench cluster --ablation    # and the fast ablation on both (minutes)

Measured on this machine, with the machine's cores (zipdpl/jobs.py):

- **start**: a local Ray instance from ``ray.init`` to its first finished task, and its shutdown;
- **overhead per job**: jobs that do nothing (``noop``), ``--tasks`` of them at once, through the
  local pool and through Ray: the wall time per job on a started back end (Ray: the instance
  already running; the pool: the difference between two runs of n and 2n jobs, each of which
  spawns its processes), and Ray's round trip of one task at a time;
- **the fast ablation** (``--ablation``): ``reproduce`` in the fast setting (1 epoch, 1 trial per
  bag state cut at 20 ticks) of models A-E x ``--seeds`` on the committed sample demos, through
  the local pool (one process per core) and through Ray, in fresh folders: the wall time of each,
  the per-job times of the rows (training, evaluation) and whether the two gave the same rows.

The figures, and what N machines would take for the full ablation, are in docs/performance.md.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from zipdpl.atomic import check_writable, write_text
from zipdpl.checks import check_int

TIMING_KEYS = ("train_s", "eval_s", "run")  # a row's fields that differ between two runs


def noop(job):
    """A job that does nothing: what is left of its time is the back end's."""
    return job


def _wall(pool, n: int) -> float:
    t0 = time.perf_counter()
    for d in pool.run(noop, list(range(n))):
        assert d.error is None, d.error
    return time.perf_counter() - t0


def bench_overhead(tasks: int = 200, rounds: int = 20) -> dict:
    """Start time and per-job overhead of a local Ray instance beside the local pool."""
    from zipdpl.jobs import LocalPool, RayCluster

    cores = os.cpu_count() or 1
    out = {"cores": cores, "tasks": tasks}
    pool = LocalPool(cores)
    n_small, n_big = _wall(pool, tasks), _wall(pool, 2 * tasks)
    out["pool_first_run_s"] = n_small  # spawning the processes, then n jobs
    out["pool_per_job_ms"] = 1000 * (n_big - n_small) / tasks
    ray_back = RayCluster("auto")
    t0 = time.perf_counter()
    ray_back.start()
    for d in ray_back.run(noop, [0]):
        assert d.error is None, d.error
    out["ray_start_s"] = time.perf_counter() - t0  # ray.init and the first task's worker
    try:
        _wall(ray_back, tasks)  # the workers started
        out["ray_per_job_ms"] = 1000 * _wall(ray_back, tasks) / tasks
        trips = [_wall(ray_back, 1) for _ in range(rounds)]
        out["ray_round_trip_ms"] = 1000 * statistics.median(trips)
    finally:
        t0 = time.perf_counter()
        ray_back.close()
        out["ray_shutdown_s"] = time.perf_counter() - t0
    return out


def bench_ablation(seeds=(0, 1, 2), models: str = "ABCDE") -> dict:
    """The fast ablation through the local pool and through Ray (module docstring)."""
    from zipdpl.experiment import SAMPLE_DEMOS
    from zipdpl.reproduce import reproduce

    cores = os.cpu_count() or 1
    out = {"models": models, "seeds": list(seeds), "cores": cores, "runs": {}}
    rows = {}
    for name, kw in (("pool", dict(jobs=cores)), ("ray", dict(cluster="auto"))):
        with tempfile.TemporaryDirectory(prefix=f"zipdpl-bench-{name}-") as tmp:
            t0 = time.perf_counter()
            rows[name] = reproduce(
                models,
                seeds,
                "fast",
                data=str(SAMPLE_DEMOS),
                out=str(Path(tmp) / "runs"),
                rows_dir=Path(tmp) / "rows",
                doc=None,
                chart=None,
                progress_bar=False,
                **kw,
            )
            wall = time.perf_counter() - t0
        train = [r["train_s"] for r in rows[name]]
        ev = [r["eval_s"] for r in rows[name]]
        out["runs"][name] = {
            "wall_s": wall,
            "jobs": len(rows[name]),
            "train_s_median": statistics.median(train),
            "eval_s_median": statistics.median(ev),
            "work_s": sum(train) + sum(ev),
        }

    def strip(r):
        return {k: v for k, v in r.items() if k not in TIMING_KEYS}

    out["same_rows"] = [strip(r) for r in rows["pool"]] == [strip(r) for r in rows["ray"]]
    return out


def print_report(r: dict) -> None:
    if "ray_start_s" in r:
        print(f"{r['cores']} cores; {r['tasks']} jobs that do nothing, at once")
        print(
            f"  local pool: first run {r['pool_first_run_s']:.2f} s (spawning the processes), "
            f"then {r['pool_per_job_ms']:.2f} ms per job"
        )
        print(
            f"  Ray: local start {r['ray_start_s']:.1f} s (to the first task's result), "
            f"{r['ray_per_job_ms']:.2f} ms per job at once, round trip of one task "
            f"{r['ray_round_trip_ms']:.1f} ms, shutdown {r['ray_shutdown_s']:.1f} s"
        )
    if "same_rows" in r:
        print(
            f"fast ablation, models {r['models']} x seeds {r['seeds']}, on {r['cores']} cores "
            "(one job per core):"
        )
        for name, x in r["runs"].items():
            print(
                f"  {name}: {x['jobs']} jobs in {x['wall_s']:.1f} s; per job, median "
                f"training {x['train_s_median']:.1f} s, evaluation {x['eval_s_median']:.1f} s; "
                f"{x['work_s']:.0f} s of work"
            )
        print(f"  the same rows on both: {'yes' if r['same_rows'] else 'NO'}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m zipdpl bench cluster",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--tasks", type=int, default=200, help="jobs that do nothing, at once")
    p.add_argument("--ablation", action="store_true", help="also the fast ablation on both")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="--ablation's seeds")
    p.add_argument("--json", help="also write the figures to this JSON file")
    a = p.parse_args(argv)
    try:
        check_int("--tasks", a.tasks)
        if a.json:
            check_writable("--json", a.json)
        r = bench_overhead(a.tasks)
        print_report(r)
        if a.ablation:
            x = bench_ablation(a.seeds)
            print_report(x)
            r["ablation"] = x
    except ValueError as e:
        print(f"zipdpl bench cluster: {e}", file=sys.stderr)
        return 2
    if a.json:
        write_text(a.json, json.dumps(r, indent=2))
    return 0
