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
and "avg". ``--workers`` runs trials in parallel processes (one torch thread each), the local
back end of zipdpl/jobs.py. They are spawned, so ``evaluate(..., workers=2)`` must be called from
a script file, a notebook or the command line, not from code piped into ``python -`` (spawned
workers re-import ``__main__``), and they end with the process that started them, however it
ends (zipdpl/lifeline.py). ``--cluster auto`` (or ``ray://HOST:PORT``) runs each trial as a Ray
task instead, on a local Ray instance or a cluster (docs/cluster.md); a trial gives the same row
on either.

Refused before the first trial: a checkpoint trained on demos of another scene version than the
simulator's (``--allow-other-scene`` evaluates it on purpose), a bag state named twice, and an
output (``--json``, ``--csv``) that is the checkpoint, another output or a path that cannot be
written. Should an output still fail after the trials (a full disk), the results are written to a
file in the temporary folder instead, and the message says where.

``policy_wrapper`` (``evaluate()`` only) wraps each worker's ``Policy`` in a controller of one's
own, e.g. a study's (``python -m zipdpl smoothing``: zipdpl/research/smoothing.py).
"""

import argparse
import csv
import functools
import json
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import zipdpl
from zipdpl.atomic import atomic_path, check_distinct, check_writable
from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.fastmode import flag_or_pick
from zipdpl.jobs import JobsFailed, add_cluster_argument
from zipdpl.sim.bag_states import BAG_STATES, check_states
from zipdpl.sim.env import EPISODE_TICKS, SCENE_VERSION
from zipdpl.sim.rollout import OUTCOMES, outcome_counts, run_episode

DEFAULT_SEED = 1000  # demos are collected from seed 0 up; evaluation seeds start well above them
FAST_TRIALS, FAST_MAX_TICKS = 2, 20  # the fast mode's (ZIPDPL_FAST=1) unless typed
FALLBACK_DIR = None
"""Where the results go when ``--json`` or ``--csv`` cannot be written after the trials (a full
disk): None, the system's temporary folder (``tempfile.gettempdir()``)."""


# Worker processes: each builds its own simulator and policy once.
_worker = {}


def _init_worker(source, command_offset, max_ticks, warmup_ticks, policy_wrapper=None, path=None):
    """A worker's start (zipdpl/jobs.py runs it once per worker process): ``source``, a loaded
    checkpoint (its ``Policy`` is built here, read from ``path``, and wrapped by
    ``policy_wrapper``) or a controller."""
    import torch

    torch.set_num_threads(1)
    from zipdpl.perf import flush_denormals
    from zipdpl.policy import Policy

    flush_denormals()  # plumbing (zipdpl/perf.py)
    from zipdpl.sim import UnzipEnv

    _close_worker()  # a Ray worker keeps its process from one evaluation to the next
    _worker["max_ticks"] = max_ticks
    if not isinstance(source, dict):  # a controller such as ``StandStill``: run as it is
        _worker["policy"] = source
    else:
        policy = Policy.from_checkpoint(
            source,
            path=path,
            use_command_offset=command_offset,
            keep_history=False,
            warmup_ticks=warmup_ticks,
            predict=False,  # the closed loop acts on the joints alone
        )
        _worker["policy"] = policy if policy_wrapper is None else policy_wrapper(policy)
    _worker["env"] = UnzipEnv()


def _close_worker():
    if "env" in _worker:
        _worker["env"].close()
    _worker.clear()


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
    policy_wrapper=None,
    allow_other_scene: bool = False,
    cluster: str | None = None,
) -> dict:
    """Run ``trials`` closed-loop trials per bag state; returns the results (``summarise``).
    ``checkpoint``: a checkpoint's path (its ``Policy`` is evaluated), or any controller with
    ``act(obs)`` and a ``name``, run as it is, e.g. ``zipdpl.sim.expert.StandStill()``, the
    baseline that holds the arm still (a controller must pickle, for ``workers`` > 1).

    ``policy_wrapper``: a callable that each worker applies to the checkpoint's ``Policy``, whose
    result it runs instead (it must pickle, e.g. a class or a ``functools.partial`` of one;
    recorded in the results by its ``name``, or its repr). ``allow_other_scene=True``: evaluate a
    checkpoint trained on demos of another scene version than the simulator's on purpose.

    ``cluster``: run the trials as Ray tasks ("auto", "ray://HOST:PORT", "HOST:PORT";
    zipdpl/jobs.py, docs/cluster.md) instead of in ``workers`` local processes."""
    from zipdpl.checkpoint import checkpoint_name, load_checkpoint
    from zipdpl.policy import WARMUP_TICKS, Policy, check_trial_warmup

    warmup_ticks = WARMUP_TICKS if warmup_ticks is None else warmup_ticks

    check_int("trials", trials)
    check_int("workers", workers)
    check_int("seed", seed, 0)
    check_int("max_ticks", max_ticks, 1, none=True, what="ticks")
    check_trial_warmup(warmup_ticks, EPISODE_TICKS)
    states = check_states(states)
    controller = checkpoint if hasattr(checkpoint, "act") else None
    if policy_wrapper is not None:
        if not callable(policy_wrapper) or controller is not None:
            raise ValueError(
                "policy_wrapper: expected a callable that wraps a checkpoint's Policy, got "
                f"{policy_wrapper!r}" + (" with a controller" if controller is not None else "")
            )
        if workers > 1 or cluster is not None:
            _check_pickles("policy_wrapper", policy_wrapper)
    if controller is not None and (workers > 1 or cluster is not None):
        _check_pickles("checkpoint (a controller)", controller)  # each worker gets a copy
    # read once: the workers get the loaded checkpoint
    ckpt = None if controller is not None else load_checkpoint(checkpoint)
    name = checkpoint_name(ckpt) if ckpt else controller.name
    trained_scene = ckpt.get("scene_version") if ckpt else None
    if ckpt and trained_scene != SCENE_VERSION and not allow_other_scene:
        raise ValueError(
            f"{checkpoint}: trained on demos of scene version {trained_scene!r}, but the "
            f"simulator is scene version {SCENE_VERSION!r}: its trials would measure it on a task "
            "it did not learn. Train it on demos of this simulator, or evaluate it on purpose "
            "with --allow-other-scene (allow_other_scene=True)"
        )
    if ckpt and (workers > 1 or cluster is not None):  # a worker's failing start: fail here
        import torch

        with torch.random.fork_rng(devices=()):  # building a model draws its initial weights
            Policy.from_checkpoint(ckpt, path=checkpoint, keep_history=False)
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
    setup = (ckpt or controller, command_offset, max_ticks, warmup_ticks, policy_wrapper)
    path = str(checkpoint) if ckpt else None
    import torch

    from zipdpl.jobs import backend

    threads = torch.get_num_threads()

    def teardown():  # where the trials ran in this process: leave it as it was
        _close_worker()
        torch.set_num_threads(threads)  # the caller's setting

    failed = []
    with backend(cluster, workers) as pool, torch.random.fork_rng(devices=()):
        # (fork_rng: the caller's torch generator as it was, wherever the trials ran)
        for done in pool.run(
            _run_job,
            jobs,
            labels=[f"trial seed {s}, state ({st})" for s, st in jobs],
            setup=(_init_worker, (*setup, path)),
            teardown=teardown,
        ):
            if done.error is not None:
                failed.append(done)
            else:
                rows.append(done.value)
            bar.update(1)
    bar.close()
    if failed:  # every other trial ran to its end: they are kept, not lost
        failures = [f"{d.label}: {d.error}" for d in failed]
        kept = keep_results(
            {"checkpoint": path, "complete": False, "rows": rows, "failed": failures}
        )
        where = f"kept in {kept}" if kept else "lost (no file could be written)"
        first = failed[0]
        raise JobsFailed(
            f"evaluate {name}: {len(failed)} of the {len(jobs)} trials failed, the first "
            f"{first.label}: {first.error}; the {len(rows)} finished trials are {where}\n"
            f"{first.detail}"
        )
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
            "policy_wrapper": None if policy_wrapper is None else describe_wrapper(policy_wrapper),
            "workers": workers,
            "cluster": cluster,
            "wall_s": round(time.time() - t0, 1),
            "zipdpl_version": zipdpl.__version__,
            "scene_version": SCENE_VERSION,  # the simulator the trials ran on
            "trained_scene_version": trained_scene,
            "allow_other_scene": allow_other_scene,
            "machine": machine(),  # trials replay exactly only on the same CPU and versions
        }
    )
    return out


def _check_pickles(name: str, thing):
    """Refuse what a spawned worker could not receive, before any worker starts."""
    try:
        pickle.dumps(thing)
    except Exception as e:
        raise ValueError(
            f"{name}: {thing!r} does not pickle ({e}), as workers > 1 need: use a class or a "
            "function defined at a module's top level, or a functools.partial of one"
        ) from None


def describe_wrapper(wrapper) -> str:
    """A policy wrapper as the results record it: its ``name`` if it has one, a
    ``functools.partial`` as ``SmoothedPolicy(beta=0.8)``, else its repr."""
    if getattr(wrapper, "name", None):
        return str(wrapper.name)
    if isinstance(wrapper, functools.partial):
        func = getattr(wrapper.func, "__qualname__", repr(wrapper.func))
        args = [repr(a) for a in wrapper.args] + [f"{k}={v!r}" for k, v in wrapper.keywords.items()]
        return f"{func}({', '.join(args)})"
    return getattr(wrapper, "__qualname__", None) or repr(wrapper)


def machine() -> dict:
    """Where trials ran: the CPU model, the platform and the versions of torch and MuJoCo.

    A trial is deterministic on one machine, but another host (the SIMD paths that MuJoCo's solver
    and torch's kernels take there) moves its numbers in the last digits, and a trial amplifies
    that; two hosts with the same label here gave different digits, so the label is a record, not
    a promise of an exact replay. ``tests/test_shipped.py`` replays committed trials within
    tolerances measured across hosts (docs/research-log.md) on every machine."""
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
        + (f"; the policy wrapped by {res['policy_wrapper']}" if res.get("policy_wrapper") else "")
        + (f"; command smoothing {res['smoothing']}" if res.get("smoothing") else "")  # older runs
        + (f"; trials cut at {res['max_ticks']} ticks" if res.get("max_ticks") else "")
        if seeds
        else ""
    )
    return "\n".join(t1 + [""] + t2 + [""] + t3 + ["", foot])


def _write_json(res, f):
    json.dump(res, f, indent=1)


def _write_csv(res, f):
    rows = res["rows"]
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)


def keep_results(res: dict):
    """Write the results as JSON to a new file in ``FALLBACK_DIR`` (what a failed ``--json``
    would have held); returns its path, or None if that fails too."""
    folder = Path(FALLBACK_DIR if FALLBACK_DIR is not None else tempfile.gettempdir())
    path = folder / f"zipdpl-evaluate-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.json"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, open(tmp, "w") as f:
            _write_json(res, f)
    except OSError:
        return None
    return path


def write_outputs(res: dict, outputs: dict, prog: str = "evaluate") -> bool:
    """Write ``outputs`` ({"--json": path, "--csv": path}); where one cannot be written after
    all (a full disk), the trials are not lost: the results go to ``keep_results``' file, or to
    stdout should that fail too, and stderr says which and where. True when all were written."""
    failed = []
    for flag, path in outputs.items():
        writer = _write_json if flag == "--json" else _write_csv
        try:
            with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
                writer(res, f)
        except OSError as e:
            failed.append(f"{flag} {path} ({e})")
        else:
            print(f"wrote {path}")
    if not failed:
        return True
    kept = keep_results(res)
    print(
        f"zipdpl {prog}: could not write {'; '.join(failed)}. The results of the "
        f"{len(res['rows'])} trials are "
        + (f"kept in {kept}" if kept else "printed below as JSON (no file could be written)"),
        file=sys.stderr,
    )
    if kept is None:
        print(json.dumps(res))
    return False


def add_trial_arguments(p: argparse.ArgumentParser):
    """The flags of a run of trials: ``evaluate``'s, and those of a study that wraps its policy
    (``python -m zipdpl smoothing``); ``run_trials`` reads them."""
    p.add_argument("--trials", type=int, default=None, help="trials per bag state (default 30)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of each state's 1st trial")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (e.g. the cores)")
    add_cluster_argument(p, "each trial as a task")
    p.add_argument("--states", default=",".join(BAG_STATES), help="e.g. i,iii (default all)")
    p.add_argument("--max-ticks", type=int, default=None, help="cut trials short (tests)")
    p.add_argument("--json", default=None, help="write the results here (JSON)")
    p.add_argument("--csv", default=None, help="write one row per trial here (CSV)")
    p.add_argument(
        "--warmup", type=int, default=None, help="ticks the robot holds still first (policy.py)"
    )
    p.add_argument(
        "--no-command-offset", action="store_true", help="send the raw predictions (policy.py)"
    )
    p.add_argument(
        "--allow-other-scene",
        action="store_true",
        help="evaluate a checkpoint trained on demos of another scene version, on purpose",
    )


def _trial_flags() -> dict[str, str]:
    """``evaluate``'s parameters as the flags of ``add_trial_arguments`` (a refusal names the
    flag): their dests, and ``warmup_ticks`` as --warmup."""
    p = argparse.ArgumentParser(add_help=False)
    add_trial_arguments(p)
    return parser_flags(p, warmup_ticks="--warmup")


def run_trials(a: argparse.Namespace, source, prog: str = "evaluate", **evaluate_kw) -> int:
    """``evaluate(source, ...)`` as a command, with the flags of ``add_trial_arguments``: the
    outputs checked before any trial (writable, neither the checkpoint nor each other), the
    tables printed, the results written (``write_outputs``). Returns the exit status: 0, 1 if an
    output could not be written after the trials, 2 for a refused input."""
    trials = flag_or_pick(a.trials, 30, FAST_TRIALS, "--trials", "{} trials per bag state")
    max_ticks = flag_or_pick(
        a.max_ticks, None, FAST_MAX_TICKS, "--max-ticks", "trials cut at {} ticks"
    )
    outputs = {flag: path for flag, path in (("--json", a.json), ("--csv", a.csv)) if path}
    try:
        for flag, path in outputs.items():  # before the trials, not after them
            check_writable(flag, path)
        check_distinct(outputs, {"--checkpoint": source} if isinstance(source, str) else {})
        res = evaluate(
            source,
            trials=trials,
            seed=a.seed,
            workers=a.workers,
            states=a.states.split(","),
            max_ticks=max_ticks,
            command_offset=not a.no_command_offset,
            warmup_ticks=a.warmup,
            allow_other_scene=a.allow_other_scene,
            cluster=a.cluster,
            **evaluate_kw,
        )
    except ValueError as e:
        print(f"zipdpl {prog}: {as_flag(str(e), _trial_flags())}", file=sys.stderr)
        return 2
    except JobsFailed as e:  # a trial raised: the message names it and where the others are
        print(f"zipdpl {prog}: {e}", file=sys.stderr)
        return 1
    print(format_table(res))
    where = f"on Ray ({a.cluster})" if a.cluster else f"with {a.workers} worker(s)"
    print(f"\n{len(res['rows'])} trials in {res['wall_s']:.0f} s {where}")
    return 0 if write_outputs(res, outputs, prog) else 1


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
    add_trial_arguments(p)
    a = p.parse_args(argv)
    from zipdpl.sim.expert import StandStill

    policy_flags = {
        "--warmup": a.warmup is not None,
        "--no-command-offset": a.no_command_offset,
        "--allow-other-scene": a.allow_other_scene,
    }
    typed = [flag for flag, on in policy_flags.items() if on]
    if a.stand_still and typed:  # flags of a checkpoint's policy: the baseline has none
        p.error(f"{typed[0]}: a setting of a checkpoint's policy; --stand-still has none")
    return run_trials(a, StandStill() if a.stand_still else a.checkpoint)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
