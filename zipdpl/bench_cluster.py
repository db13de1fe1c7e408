"""The job back ends timed side by side: ``python -m zipdpl bench cluster``. Plumbing.

    python -m zipdpl bench cluster               # start time and per-job overhead (a minute)
    python -m zipdpl bench cluster --ablation    # and the fast ablation on both (minutes)

Measured on this machine, with the machine's cores (zipdpl/jobs.py):

- **start**: a local Ray instance from ``ray.init`` to its first finished task, and its shutdown;
- **overhead per job**: jobs that do nothing (``noop``), ``--tasks`` of them at once, through the
  local pool and through Ray: the time to the first result (the pool spawns its processes at
  each run) and then the time per job between the first result and the last, and Ray's round
  trip of one task at a time on its started workers;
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
from zipdpl.cli import as_flag, parser_flags

TIMING_KEYS = ("train_s", "eval_s", "run")  # a row's fields that differ between two runs


def noop(job):
    """A job that does nothing: what is left of its time is the back end's."""
    return job


def _timed(pool, n: int) -> tuple[float, float]:
    """(seconds to the first job's result, ms per job after it) for ``n`` no-op jobs at once:
    the first includes starting the workers; the second is the back end's steady overhead."""
    t0 = time.perf_counter()
    stamps = []
    for d in pool.run(noop, list(range(n))):
        assert d.error is None, d.error
        stamps.append(time.perf_counter() - t0)
    return stamps[0], 1000 * (stamps[-1] - stamps[0]) / max(1, n - 1)


def bench_overhead(tasks: int = 200, rounds: int = 20) -> dict:
    """Start time and per-job overhead of a local Ray instance beside the local pool."""
    from zipdpl.jobs import LocalPool, RayCluster

    cores = os.cpu_count() or 1
    out = {"cores": cores, "tasks": tasks}
    # the pool spawns its processes at every run: the first result waits for them
    out["pool_start_s"], out["pool_per_job_ms"] = _timed(LocalPool(cores), tasks)
    ray_back = RayCluster("auto")
    t0 = time.perf_counter()
    try:  # from the start: a failure anywhere still shuts the local instance down
        ray_back.start()
        _timed(ray_back, 1)
        out["ray_start_s"] = time.perf_counter() - t0  # importing Ray, ray.init, the first worker
        _timed(ray_back, tasks)  # every worker started
        out["ray_per_job_ms"] = _timed(ray_back, tasks)[1]
        trips = [_timed(ray_back, 1)[0] for _ in range(rounds)]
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
            f"  local pool: first result after {r['pool_start_s']:.2f} s (spawning the "
            f"processes), then {r['pool_per_job_ms']:.2f} ms per job"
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
        for s in a.seeds:  # before the overhead's bench, not after it
            check_int("--seeds", s, 0, what="(training seeds)")
        if a.json:
            check_writable("--json", a.json)
        r = bench_overhead(a.tasks)
        print_report(r)
        if a.ablation:
            x = bench_ablation(a.seeds)
            print_report(x)
            r["ablation"] = x
    except ValueError as e:
        print(f"zipdpl bench cluster: {as_flag(str(e), parser_flags(p))}", file=sys.stderr)
        return 2
    if a.json:
        write_text(a.json, json.dumps(r, indent=2))
    return 0
