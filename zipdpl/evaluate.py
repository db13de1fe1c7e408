"""Evaluation by closed-loop trials, with the paper's protocol and its Tables I and II.

Paper, Sec. IV-B: for each of the three initial bag states, 30 trials; a trial succeeds if the bag
is unzipped within 10 s. Table I gives the success rate per state and over all; Table II the maximum
and average load on the fingertips, over successful trials.

    python -m zipdpl evaluate --checkpoint data/sample/checkpoints/D.pt --trials 30 --seed 1000 \\
        --workers 2 --json out/eval_D.json

Here a trial is ``run_episode`` (zipdpl/sim/rollout.py) with a ``Policy``: 200 ticks at 20 Hz, ended
early by success (progress >= 0.98) or a dropped puller; each trial's row says how it ended
(``outcome``: opened, dropped, jammed, stalled or slow), and the tables count the outcomes per
bag state beside the success rates. Seeds: trial k of every state uses seed
``seed + k``; evaluation refuses seeds that made the checkpoint's demonstrations. Loads per state:
``load_max`` is the mean over successful trials of each trial's largest load, ``load_mean`` the mean
of each trial's average load (N, the force of the pads on the puller), as the paper reports "max"
and "avg". ``--workers`` runs trials in parallel processes (one torch thread each). They are
spawned, so ``evaluate(..., workers=2)`` must be called from a script file, a notebook or the
command line, not from code piped into ``python -`` (spawned workers re-import ``__main__``).
"""

import argparse
import csv
import json
import multiprocessing as mp
import sys
import time

import numpy as np
from tqdm import tqdm

import zipdpl
from zipdpl.atomic import atomic_path, check_writable
from zipdpl.checks import check_int
from zipdpl.fastmode import flag_or_pick
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.env import SCENE_VERSION
from zipdpl.sim.rollout import OUTCOMES, outcome_counts, run_episode

DEFAULT_SEED = 1000  # demos are collected from seed 0 up; evaluation seeds start well above them
FAST_TRIALS, FAST_MAX_TICKS = 2, 20  # the fast mode's (ZIPDPL_FAST=1) unless typed


# Worker processes: each builds its own simulator and policy once.
_worker = {}


def _init_worker(source, command_offset, max_ticks, warmup_ticks, smoothing=0.0):
    """``source``: a loaded checkpoint (its ``Policy`` is built here) or a controller."""
    import torch

    torch.set_num_threads(1)
    from zipdpl.perf import flush_denormals
    from zipdpl.policy import Policy

    flush_denormals()  # plumbing (zipdpl/perf.py)
    from zipdpl.sim import UnzipEnv

    _worker["env"] = UnzipEnv()
    _worker["max_ticks"] = max_ticks
    if not isinstance(source, dict):  # a controller such as ``StandStill``: run as it is
        _worker["policy"] = source
        return
    policy = Policy.from_checkpoint(
        source,
        use_command_offset=command_offset,
        keep_history=False,
        warmup_ticks=warmup_ticks,
    )
    if smoothing:  # a study, measured and not adopted (zipdpl/research/smoothing.py)
        from zipdpl.research.smoothing import SmoothedPolicy

        policy = SmoothedPolicy(policy, smoothing)
    _worker["policy"] = policy


def _run_job(job):
    seed, state = job
    return run_episode(
        _worker["env"], _worker["policy"], seed, state, max_ticks=_worker["max_ticks"]
    )


def evaluate(
    checkpoint,
    trials: int = 30,
    seed: int = DEFAULT_SEED,
    workers: int = 1,
    states=BAG_STATES,
    max_ticks: int | None = None,
    command_offset: bool = True,
    progress_bar: bool = True,
    warmup_ticks: int | None = None,
    smoothing: float = 0.0,
) -> dict:
    """Run ``trials`` closed-loop trials per bag state; returns the results (``summarise``).
    ``checkpoint``: a checkpoint's path (its ``Policy`` is evaluated), or any controller with
    ``act(obs)`` and a ``name``, run as it is, e.g. ``zipdpl.sim.expert.StandStill()``, the
    baseline that holds the arm still (a controller must pickle, for ``workers`` > 1)."""
    from zipdpl.checkpoint import checkpoint_name, load_checkpoint
    from zipdpl.policy import WARMUP_TICKS

    warmup_ticks = WARMUP_TICKS if warmup_ticks is None else warmup_ticks

    check_int("trials", trials)
    check_int("workers", workers)
    check_int("seed", seed, 0)
    check_int("max_ticks", max_ticks, 1, none=True, what="ticks")
    check_int("warmup_ticks", warmup_ticks, 0, what="ticks")
    states = list(states)
    for s in states:
        if s not in BAG_STATES:
            raise ValueError(f"states: expected bag states among {BAG_STATES}, got {s!r}")
    if smoothing:  # checked before any work (``SmoothedPolicy`` checks it again in each worker)
        from zipdpl.research.smoothing import check_beta

        check_beta(smoothing)
    controller = checkpoint if hasattr(checkpoint, "act") else None
    # read once: the workers get the loaded checkpoint
    ckpt = None if controller is not None else load_checkpoint(checkpoint)
    name = checkpoint_name(ckpt) if ckpt else controller.name
    seeds = list(range(seed, seed + trials))
    overlap = sorted(set(seeds) & set(ckpt.get("demo_seeds", []) if ckpt else ()))
    if overlap:
        raise ValueError(
            f"seeds {seeds[0]}..{seeds[-1]} overlap the seeds of the checkpoint's demonstrations "
            f"({overlap[:5]}{' ...' if len(overlap) > 5 else ''}): choose another --seed"
        )
    jobs = [(s, st) for st in states for s in seeds]
    t0 = time.time()
    bar = tqdm(
        total=len(jobs),
        desc=f"evaluate {name}",
        disable=not progress_bar,
    )
    rows = []
    if workers == 1:
        import torch

        threads = torch.get_num_threads()
        _init_worker(ckpt or controller, command_offset, max_ticks, warmup_ticks, smoothing)
        try:
            for job in jobs:
                rows.append(_run_job(job))
                bar.update(1)
        finally:
            _worker["env"].close()
            _worker.clear()
            torch.set_num_threads(threads)  # leave the caller's setting as it was
    else:
        ctx = mp.get_context("spawn")  # a fresh interpreter per worker: no forked torch threads
        with ctx.Pool(
            workers,
            initializer=_init_worker,
            initargs=(ckpt or controller, command_offset, max_ticks, warmup_ticks, smoothing),
        ) as pool:
            for r in pool.imap_unordered(_run_job, jobs):
                rows.append(r)
                bar.update(1)
    bar.close()
    order = {st: i for i, st in enumerate(states)}
    rows.sort(key=lambda r: (order[r["bag_state"]], r["seed"]))
    out = summarise(rows, states)
    out.update(
        {
            "checkpoint": str(checkpoint) if ckpt else None,
            "variant": ckpt["variant"] if ckpt else name,
            "epoch": ckpt["epoch"] if ckpt else None,
            "trials_per_state": trials,
            "seeds": [seeds[0], seeds[-1]],
            "max_ticks": max_ticks,
            "command_offset": command_offset,
            "warmup_ticks": warmup_ticks,
            "smoothing": smoothing,
            "workers": workers,
            "wall_s": round(time.time() - t0, 1),
            "zipdpl_version": zipdpl.__version__,
            "scene_version": SCENE_VERSION,  # the simulator the trials ran on
            "trained_scene_version": ckpt.get("scene_version") if ckpt else None,
            "machine": machine(),  # trials replay exactly only on the same CPU and versions
        }
    )
    return out


def machine() -> dict:
    """Where trials ran: the CPU model, the platform and the versions of torch and MuJoCo.

    A trial is deterministic on one machine, but another CPU (its SIMD paths in MuJoCo's solver and
    torch's kernels) moves its numbers in the last digits, and a trial amplifies that: the shipped
    D's 90 trials rerun on a second CPU ended the same way, with ticks within 2 and loads within
    2.5 % (docs/results.md). ``tests/test_shipped.py`` asks for an exact replay only where this
    matches the evaluation's."""
    import platform

    import mujoco
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "platform": platform.platform(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
    }


def summarise(rows: list[dict], states=BAG_STATES) -> dict:
    """Per-state and overall success rate, and loads over successful trials (Tables I and II)."""

    def block(rs):
        ok = [r for r in rs if r["success"]]
        return {
            "trials": len(rs),
            "successes": len(ok),
            "success_rate": len(ok) / len(rs) if rs else float("nan"),
            "dropped": sum(r["dropped"] for r in rs),
            "outcomes": outcome_counts(rs),
            "mean_progress": float(np.mean([r["progress"] for r in rs])) if rs else float("nan"),
            "load_max": float(np.mean([r["load_max"] for r in ok])) if ok else None,
            "load_mean": float(np.mean([r["load_mean"] for r in ok])) if ok else None,
            "load_max_std": float(np.std([r["load_max"] for r in ok])) if ok else None,
            "load_mean_std": float(np.std([r["load_mean"] for r in ok])) if ok else None,
        }

    return {
        "states": {st: block([r for r in rows if r["bag_state"] == st]) for st in states},
        "overall": block(rows),
        "rows": rows,
    }


def format_table(res: dict) -> str:
    """Tables I and II as Markdown, with the seeds used."""
    states = list(res["states"])
    name = res.get("variant", "?")
    head = "| Model | " + " | ".join(f"({s})" for s in states) + " | Total |"
    sep = "|---" * (len(states) + 2) + "|"

    def pct(b):
        return f"{100 * b['success_rate']:.1f} % ({b['successes']}/{b['trials']})"

    t1 = [
        "Table I: success rate per initial bag state",
        "",
        head,
        sep,
        f"| {name} | "
        + " | ".join(pct(res["states"][s]) for s in states)
        + f" | {pct(res['overall'])} |",
    ]

    def load(b):
        if b["load_max"] is None:
            return "- | -"
        return f"{b['load_max']:.1f} | {b['load_mean']:.1f}"

    t2 = [
        "Table II: fingertip load over successful trials, N (max: mean of each trial's maximum; "
        "avg: mean of each trial's average)",
        "",
        "| Model | " + " | ".join(f"({s}) max | ({s}) avg" for s in states) + " |",
        "|---" * (2 * len(states) + 1) + "|",
        f"| {name} | " + " | ".join(load(res["states"][s]) for s in states) + " |",
    ]
    t3 = [
        "How the trials ended (zipdpl/sim/rollout.py)",
        "",
        "| Model | state | " + " | ".join(OUTCOMES) + " |",
        "|---" * (len(OUTCOMES) + 2) + "|",
    ] + [
        f"| {name} | ({s}) | "
        + " | ".join(str(res["states"][s]["outcomes"][k]) for k in OUTCOMES)
        + " |"
        for s in states
    ]
    seeds = res.get("seeds")
    foot = (
        f"{res.get('trials_per_state')} trials per state, seeds {seeds[0]}-{seeds[1]} in each "
        f"state; "
        + (
            f"checkpoint {res.get('checkpoint')} (epoch {res.get('epoch')})"
            if res.get("epoch") is not None
            else f"the controller {name!r}"
        )
        + (f"; warm-up {res.get('warmup_ticks')} ticks" if res.get("epoch") is not None else "")
        + (f"; command smoothing {res['smoothing']}" if res.get("smoothing") else "")
        + (f"; trials cut at {res['max_ticks']} ticks" if res.get("max_ticks") else "")
        if seeds
        else ""
    )
    return "\n".join(t1 + [""] + t2 + [""] + t3 + ["", foot])


def write_results(res: dict, json_path=None, csv_path=None):
    """Write the results as JSON (everything) and CSV (one row per trial), atomically."""
    for path, writer in ((json_path, _write_json), (csv_path, _write_csv)):
        if path is None:
            continue
        with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
            writer(res, f)


def _write_json(res, f):
    json.dump(res, f, indent=1)


def _write_csv(res, f):
    rows = res["rows"]
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m zipdpl evaluate", description=__doc__.split("\n")[0]
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--checkpoint", help="a checkpoint.pt from python -m zipdpl train")
    which.add_argument(
        "--stand-still",
        action="store_true",
        help="the baseline instead of a model: the arm held still, the gripper shut",
    )
    p.add_argument("--trials", type=int, default=None, help="trials per bag state (default 30)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of each state's 1st trial")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (e.g. the cores)")
    p.add_argument("--states", default=",".join(BAG_STATES), help="e.g. i,iii (default all)")
    p.add_argument("--max-ticks", type=int, default=None, help="cut trials short (tests)")
    p.add_argument("--json", default=None, help="write the results here (JSON)")
    p.add_argument("--csv", default=None, help="write one row per trial here (CSV)")
    p.add_argument(
        "--warmup", type=int, default=None, help="ticks the robot holds still first (policy.py)"
    )
    p.add_argument(
        "--smoothing",
        type=float,
        default=0.0,
        help="low-pass the arm's steps, 0 to <1 (a study: zipdpl/research/smoothing.py)",
    )
    p.add_argument(
        "--no-command-offset", action="store_true", help="send the raw predictions (policy.py)"
    )
    a = p.parse_args(argv)
    from zipdpl.sim.expert import StandStill

    trials = flag_or_pick(a.trials, 30, FAST_TRIALS, "--trials", "{} trials per bag state")
    max_ticks = flag_or_pick(
        a.max_ticks, None, FAST_MAX_TICKS, "--max-ticks", "trials cut at {} ticks"
    )
    try:
        for flag, path in (("--json", a.json), ("--csv", a.csv)):
            if path is not None:  # before the trials, not after them
                check_writable(flag, path)
        res = evaluate(
            StandStill() if a.stand_still else a.checkpoint,
            trials=trials,
            seed=a.seed,
            workers=a.workers,
            states=a.states.split(","),
            max_ticks=max_ticks,
            command_offset=not a.no_command_offset,
            warmup_ticks=a.warmup,
            smoothing=a.smoothing,
        )
    except ValueError as e:
        print(f"zipdpl evaluate: {e}", file=sys.stderr)
        return 2
    print(format_table(res))
    print(f"\n{len(res['rows'])} trials in {res['wall_s']:.0f} s with {a.workers} worker(s)")
    write_results(res, a.json, a.csv)
    for path in (a.json, a.csv):
        if path:
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
