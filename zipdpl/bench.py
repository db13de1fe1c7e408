"""Benchmarks: ``python -m zipdpl bench`` (all of them), or one: ``bench model``, ``bench sim``,
``bench policy``, ``bench eval``. docs/performance.md keeps the figures and what bounds each.

``bench train`` times the trainer's update on float32 beside its fast paths (bfloat16 autocast,
``torch.compile``) against this CPU's matrix-product rates: zipdpl/bench_train.py.

``bench cluster`` times the job back ends, Ray's start and per-task overhead beside the local
process pool (and with ``--ablation`` the fast ablation on both): zipdpl/bench_cluster.py, its
own flags (``python -m zipdpl bench cluster --help``).

``bench policy`` times one closed-loop tick of ``Policy.act`` (observation in, joint targets out:
scaling, ``model.step``, SMT decode, scaling back) on real observations from the simulator, with
the shipped checkpoint (or ``--checkpoint``); median and 95th percentile over 200 ticks, with
torch's default threads and with one thread; and at one thread, timed in turn with it tick by
tick, the evaluation's workers' tick, which computes the joints alone (``Policy(predict=False)``:
none of the image's, tactility's and points' predictions), its actions checked against the full
tick's.

``bench model`` measures, on the machine it runs on, with random inputs at the paper's sizes:
- one training epoch of a variant (default D) with the recipe's settings: 36 sequences x 200
  steps cut into the recipe's 100-tick windows, in batches of 18, each through the trainer's own
  update (forward, combined loss, backward, Adam step), with the model's sequence ``forward``
  (CNNs over all frames at once, only the LSTM stepping through time);
- the same epoch running the model step by step (``step`` inside a loop over time, backward through
  the whole unrolled sequence), the way many spatial-attention trainers are written, and the ratio;
- the closed-loop latency of one ``step`` (batch 1, no gradient);
- the parameter count of every variant A-E.
Each time is the median of ``--repeats`` runs after one warm-up. Figures go to docs/model.md.

``bench eval`` times closed-loop evaluation trials (``zipdpl.evaluate``) of the shipped checkpoint
with 1 worker and with one per CPU core: trials per minute and simulated ticks per second (trials
end early on success or a drop, so both are given). ``bench`` alone also prints the wall time of
the whole reproduction (``python -m zipdpl reproduce``) as its committed rows recorded it; that one
is read, not measured again (it takes hours).
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time

import torch

from zipdpl.atomic import check_writable, write_text
from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.model import VARIANTS, DeepPredictiveModel, ModelOutput, count_parameters
from zipdpl.perf import keep_freed_memory


def _random_batch(cfg, b, t, generator):
    s = cfg.image_size
    image = torch.rand(b, t, 3, s, s, generator=generator)
    tactile = torch.rand(b, t, 6, 4, 4, generator=generator) if cfg.use_tactile else None
    joints = torch.rand(b, t, cfg.joints, generator=generator)
    return image, tactile, joints


def _stepwise_forward(model, image, tactile, joints):
    """The model run step by step over time, outputs stacked back into a sequence."""
    state, outs = None, []
    for t in range(image.shape[1]):
        o = model.step(image[:, t], None if tactile is None else tactile[:, t], joints[:, t], state)
        state = o.state
        outs.append(o)

    def stack(name):
        vals = [getattr(o, name) for o in outs]
        return None if vals[0] is None else torch.stack(vals, dim=1)

    stacked = {n: stack(n) for n in ModelOutput.PER_TICK}
    return ModelOutput(**stacked, step_range=outs[0].step_range, state=state)


def time_epoch(variant="D", sequences=36, steps=200, batch=18, stepwise=False, seed=0):
    """Seconds for one training epoch of the recipe (``zipdpl.train.TrainConfig``'s defaults: its
    windows, labels, joint output and loss weights) on random data: every batch through the
    trainer's own ``update`` (forward, combined loss, backward, Adam). ``stepwise``: the forward
    hook runs ``model.step`` in a loop over time instead of the sequence ``forward``."""
    from zipdpl.train import Batch, TrainConfig, update

    tc = TrainConfig(variant=variant)
    cfg = tc.model_config()
    torch.manual_seed(seed)
    model = DeepPredictiveModel(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, betas=tc.betas)
    g = torch.Generator().manual_seed(seed)
    window = min(tc.window or steps, steps)  # the recipe's windows (whole sequences if shorter)
    windows = sequences * max(1, steps // window)  # the windows the recipe cuts in an epoch
    batches = []
    for i in range(0, windows, batch):
        n = min(batch, windows - i)
        image, tactile, joints = _random_batch(cfg, n, window, g)
        data = {"image": image, "tactile": tactile, "joints": joints, "joints_target": joints}
        items = torch.zeros(n, dtype=torch.long)
        batches.append(Batch(data, data, items, items, None, g, (0.0, 0.0)))
    forward = _stepwise_hook if stepwise else None  # None: the trainer's teacher forcing
    alpha, weight = tc.schedule()(0), tc.loss_weights()
    t0 = time.perf_counter()
    for b in batches:
        update(model, opt, b, alpha, weight, forward)
    return time.perf_counter() - t0


def _stepwise_hook(model, batch):
    x = batch.inputs
    return _stepwise_forward(model, x["image"], x["tactile"], x["joints"])


@torch.no_grad()
def time_step(variant="D", ticks=200, seed=0):
    # ticks: a 10-s trial at 20 Hz; the first 10 are left out of the median as warm-up
    """Median seconds of one closed-loop ``step`` (batch 1, no gradient)."""
    torch.manual_seed(seed)
    cfg = VARIANTS[variant]
    model = DeepPredictiveModel(cfg).eval()
    g = torch.Generator().manual_seed(seed)
    image, tactile, joints = _random_batch(cfg, 1, ticks, g)
    state, times = None, []
    for t in range(ticks):
        t0 = time.perf_counter()
        out = model.step(
            image[:, t], None if tactile is None else tactile[:, t], joints[:, t], state
        )
        state = out.state
        times.append(time.perf_counter() - t0)
    return statistics.median(times[10:])


def bench_model(variant="D", repeats=3, sequences=36, steps=200, batch=18) -> dict:
    """All ``bench model`` figures as a dict."""
    for name, value in dict(repeats=repeats, sequences=sequences, steps=steps, batch=batch).items():
        check_int(name, value)
    keep_freed_memory()  # as training does (zipdpl/perf.py)

    def median_of(fn):
        fn()  # warm-up
        return statistics.median(fn() for _ in range(repeats))

    kw = dict(variant=variant, sequences=sequences, steps=steps, batch=batch)
    epoch = median_of(lambda: time_epoch(**kw))
    epoch_stepwise = median_of(lambda: time_epoch(**kw, stepwise=True))
    return {
        "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
        "torch": torch.__version__,
        "variant": variant,
        "sizes": f"{sequences} sequences x {steps} steps in the recipe's windows, batch {batch}",
        "epoch_s": epoch,
        "epoch_stepwise_s": epoch_stepwise,
        "stepwise_over_forward": epoch_stepwise / epoch,
        "step_ms": 1e3 * time_step(variant),
        "parameters": {v: count_parameters(DeepPredictiveModel(c)) for v, c in VARIANTS.items()},
    }


def bench_policy(checkpoint=None, ticks: int = 200) -> dict:
    """Latency of ``Policy.act`` on simulator observations (see the module docstring)."""
    import numpy as np

    from zipdpl.checkpoint import SHIPPED
    from zipdpl.policy import Policy
    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.expert import ScriptedExpert
    from zipdpl.sim.rollout import run_episode

    checkpoint = checkpoint or SHIPPED
    check_int("ticks", ticks, 10)
    policy = Policy.from_checkpoint(checkpoint, keep_history=False)  # refused before any work
    env = UnzipEnv()
    frames = []  # observations of a real trial (the expert's, so that the arm moves)
    run_episode(
        env,
        ScriptedExpert(env),
        1000,
        "i",
        max_ticks=ticks - 1,
        on_tick=lambda tick, obs, info, action: frames.append(obs),
    )
    env.close()
    out = {"checkpoint": str(checkpoint), "ticks": len(frames)}
    # the evaluation's workers' tick: the joints alone (Policy(predict=False)), timed beside the
    # full tick at one thread, tick by tick in turn, each policy with its own state
    joints_only = Policy.from_checkpoint(checkpoint, keep_history=False, predict=False)
    threads = torch.get_num_threads()
    runs = [  # (threads, {label: policy}): the policies of one run timed tick by tick in turn
        (threads, {"default": policy}),
        (1, {"1 thread": policy, "1 thread, joints only": joints_only}),
    ]
    same = True
    for n, policies in runs:
        torch.set_num_threads(n)
        for p in policies.values():
            p.reset()
            for o in frames[:10]:
                p.act(o)  # warm-up
            p.reset()
        times = {label: [] for label in policies}
        for o in frames:
            actions = []
            for label, p in policies.items():
                t0 = time.perf_counter()
                actions.append(p.act(o))
                times[label].append(time.perf_counter() - t0)
            same = same and all(np.array_equal(a, actions[0]) for a in actions)
        for label, ts in times.items():
            out[label] = {
                "threads": n,
                "median_ms": 1e3 * float(np.median(ts)),
                "p95_ms": 1e3 * float(np.percentile(ts, 95)),
            }
    torch.set_num_threads(threads)
    out["joints_only_same_actions"] = bool(same)
    return out


def bench_eval(checkpoint=None, trials: int = 2, workers: int | None = None) -> dict:
    """Evaluation speed: ``trials`` per bag state, with 1 worker and with ``workers`` (default:
    one per CPU core)."""
    from zipdpl.checkpoint import SHIPPED
    from zipdpl.evaluate import evaluate

    checkpoint = checkpoint or SHIPPED
    workers = workers or os.cpu_count() or 1
    check_int("trials", trials)
    check_int("workers", workers)
    out = {"checkpoint": str(checkpoint), "trials_per_state": trials, "runs": []}
    for w in sorted({1, workers}):
        t0 = time.perf_counter()
        res = evaluate(checkpoint, trials=trials, workers=w, progress_bar=False)
        wall = time.perf_counter() - t0
        ticks = sum(r["ticks"] for r in res["rows"])
        out["runs"].append(
            {
                "workers": w,
                "trials": len(res["rows"]),
                "wall_s": wall,
                "trials_per_min": 60 * len(res["rows"]) / wall,
                "ticks_per_s": ticks / wall,
                "mean_ticks": ticks / len(res["rows"]),
            }
        )
    return out


def print_eval_report(r: dict) -> None:
    print(f"zipdpl bench eval  ({platform.machine()}, {os.cpu_count()} cores), {r['checkpoint']}")
    for x in r["runs"]:
        print(
            f"  {x['workers']} worker(s): {x['trials']} trials in {x['wall_s']:.1f} s = "
            f"{x['trials_per_min']:.1f} trials/min, {x['ticks_per_s']:.0f} ticks/s "
            f"(mean trial {x['mean_ticks']:.0f} of 200 ticks; includes the workers' start-up)"
        )


def reproduction_time(rows_dir=None) -> dict | None:
    """The recorded wall time of the reproduction: the training and evaluation seconds that its
    committed rows hold (None when there are none)."""
    from zipdpl.reproduce import DEFAULT_ROWS, load_rows

    try:
        rows = load_rows(rows_dir or DEFAULT_ROWS)
    except ValueError:
        return None
    train = sum(r.get("train_s") or 0 for r in rows)
    ev = sum(r.get("eval_s") or 0 for r in rows)
    return {"runs": len(rows), "train_s": train, "eval_s": ev, "total_s": train + ev}


def print_policy_report(r: dict) -> None:
    print(f"zipdpl bench policy  ({platform.machine()}, torch {torch.__version__})")
    print(
        f"  Policy.act, observation in -> joint targets out, {r['ticks']} ticks, {r['checkpoint']}"
    )
    for label in ("default", "1 thread", "1 thread, joints only"):
        x = r[label]
        print(
            f"  {label:>21} ({x['threads']} threads): median {x['median_ms']:.2f} ms, "
            f"95th percentile {x['p95_ms']:.2f} ms  (target <= 5 ms)"
        )
    ratio = r["1 thread, joints only"]["median_ms"] / r["1 thread"]["median_ms"]
    same = "the same actions" if r["joints_only_same_actions"] else "DIFFERENT actions"
    print(
        f"  joints only (Policy(predict=False), the evaluation's workers' tick): {ratio:.2f}x "
        f"the full tick, timed in turn with it; {same} on every tick"
    )


def print_model_report(r: dict) -> None:
    print(f"zipdpl bench model  ({r['machine']}, torch {r['torch']})")
    print(f"  variant {r['variant']}, {r['sizes']}, the recipe's update (zipdpl.train.update)")
    print(f"  training epoch, sequence forward : {r['epoch_s']:7.2f} s   (target <= 5 s)")
    print(f"  training epoch, step by step     : {r['epoch_stepwise_s']:7.2f} s")
    print(f"  step-by-step / forward           : {r['stepwise_over_forward']:7.2f} x (target >= 3)")
    print(f"  closed-loop step (batch 1)       : {r['step_ms']:7.2f} ms  (target <= 5 ms)")
    print("  parameters: " + ", ".join(f"{v} {n:,}" for v, n in r["parameters"].items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m zipdpl bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "what",
        nargs="?",
        default="all",
        choices=["all", "model", "train", "sim", "policy", "eval"],
        help="what to benchmark (default: all)",
    )
    parser.add_argument("--trials", type=int, default=2, help="bench eval: trials per bag state")
    parser.add_argument("--checkpoint", default=None, help="bench policy: the checkpoint")
    parser.add_argument("--variant", default="D", choices=sorted(VARIANTS))
    parser.add_argument("--repeats", type=int, default=3, help="timed runs (the median is shown)")
    parser.add_argument("--sequences", type=int, default=36, help="sequences per epoch")
    parser.add_argument("--steps", type=int, default=200, help="time steps per sequence")
    parser.add_argument(
        "--batch", type=int, default=18, help="sequences per batch (bench train: windows)"
    )
    parser.add_argument("--threads", type=int, default=1, help="bench train: torch threads")
    parser.add_argument(
        "--device",
        default="cpu",
        help="bench train: cpu or cuda, where the demos, the model and the update go (%(default)s)",
    )
    parser.add_argument(
        "--paths",
        default="float32,bfloat16,compile,compile+bfloat16",
        help="bench train: the update's paths, the first the baseline (%(default)s)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="bench train: a ModelConfig field of the model timed, as train's --set (repeatable)",
    )
    parser.add_argument(
        "--versus",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="bench train: a second model, the first with this ModelConfig field, timed beside it "
        "on the float32 path (repeatable)",
    )
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="bench train: also where float32's update spends its time (torch's profiler)",
    )
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args, rest = parser.parse_known_args(argv)
    if args.what == "sim":
        try:
            from zipdpl.sim import bench as sim_bench
        except ImportError as e:
            parser.error(f"the simulator is not available: {e}")
        if args.json is not None:
            try:
                check_writable("--json", args.json)
            except ValueError as e:
                parser.error(str(e))
        _write_json(args.json, sim_bench.run(rest))
        return 0
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        check_args(args)  # every flag, before minutes of benchmarks
    except ValueError as e:
        parser.error(as_flag(str(e), parser_flags(parser)))
    try:
        if args.what == "all":
            return _bench_all(args, parser)
        if args.what == "policy":
            r = bench_policy(args.checkpoint)
            print_policy_report(r)
        elif args.what == "eval":
            r = bench_eval(args.checkpoint, args.trials)
            print_eval_report(r)
        elif args.what == "train":
            from zipdpl import bench_train

            paths = tuple(args.paths.split(","))
            r = bench_train.bench_train(
                args.variant,
                args.threads,
                args.repeats,
                paths,
                batch_size=args.batch,
                overrides=args.overrides,
                breakdown=args.breakdown,
                versus=args.versus_fields,
                device=args.device,
            )
            bench_train.print_report(r)
        else:
            r = _bench_model(args)
    except ValueError as e:
        print(f"zipdpl bench: {as_flag(str(e), parser_flags(parser))}", file=sys.stderr)
        return 2
    _write_json(args.json, r)
    return 0


def check_args(args) -> None:
    """Refuse a bad flag of ``bench`` before any benchmark runs: sizes, the checkpoint (read and
    checked), the JSON output path, the --set settings (bench train)."""
    for name in ("trials", "repeats", "sequences", "steps", "batch", "threads"):
        check_int(f"--{name}", getattr(args, name))
    if args.checkpoint is not None and args.what not in ("all", "policy", "eval"):
        raise ValueError(
            f"--checkpoint: bench policy and bench eval run a checkpoint, not bench {args.what} "
            "(it times a fresh model)"
        )
    if args.checkpoint is not None:
        from zipdpl.checkpoint import load_checkpoint

        load_checkpoint(args.checkpoint)
    if args.json is not None:
        check_writable("--json", args.json)
    if args.breakdown and args.what != "train":
        raise ValueError(f"--breakdown: only bench train profiles its update, not {args.what!r}")
    if args.set and args.what != "train":
        raise ValueError(f"--set: only bench train times a model with settings, not {args.what!r}")
    if args.versus and args.what != "train":
        raise ValueError(f"--versus: only bench train times a second model, not {args.what!r}")
    if args.device != "cpu":
        if args.what != "train":
            raise ValueError(f"--device: only bench train runs on a GPU, not {args.what!r}")
        from zipdpl.train import pick_device

        try:
            pick_device(args.device)
        except ValueError as e:
            raise ValueError(f"--{e}") from None
        if args.breakdown:
            raise ValueError("--breakdown: the profile sums CPU operators; not with --device")
    from zipdpl.train_cli import parse_settings

    args.overrides = parse_settings(args.set)
    args.versus_fields = parse_settings(args.versus)
    for flag, fields in (("--set", args.overrides), ("--versus", args.versus_fields)):
        if fields:
            from zipdpl.model import get_variant

            try:
                get_variant(args.variant, **{**args.overrides, **fields})
            except (TypeError, ValueError) as e:
                raise ValueError(f"{flag}: {e}") from None


def _bench_model(args) -> dict:
    r = bench_model(
        args.variant,
        repeats=args.repeats,
        sequences=args.sequences,
        steps=args.steps,
        batch=args.batch,
    )
    print_model_report(r)
    return r


def _write_json(path, figures) -> None:
    if path:
        write_text(path, json.dumps(figures, indent=2))


def _bench_all(args, parser) -> int:
    """Every benchmark, one after the other, on this machine; then the recorded reproduction."""
    from zipdpl.sim import bench as sim_bench

    figures = {}
    r = sim_bench.bench(3)
    sim_bench.print_report(r, 3)
    figures["sim"] = r
    figures["model"] = _bench_model(args)
    r = bench_policy(args.checkpoint)
    print_policy_report(r)
    figures["policy"] = r
    r = bench_eval(args.checkpoint, args.trials)
    print_eval_report(r)
    figures["eval"] = r
    r = reproduction_time()
    figures["reproduction"] = r
    if r is None:
        print(
            "reproduction: no committed rows in data/sample/ablation (python -m zipdpl reproduce)"
        )
    else:
        print(
            f"reproduction (recorded by its {r['runs']} committed runs, not timed now): "
            f"{r['total_s'] / 3600:.2f} h = training {r['train_s'] / 3600:.2f} h + "
            f"evaluation {r['eval_s'] / 3600:.2f} h"
        )
    _write_json(args.json, figures)
    return 0
