"""The fit that cannot hide: a model's teacher-forced command error on the expert's own trials.

    python -m zipdpl fit --checkpoint data/sample/checkpoints/D.pt                # seeds 2000-2004
    python -m zipdpl fit --checkpoint out/train/D/checkpoint.pt --trials 10 --json out/fit.json

Not in the paper (it reports closed-loop success only); a measurement of how well a model predicts
the motion before any closed-loop trial. The scripted expert runs a trial on each seed and bag
state. At every tick the policy sees the expert's observation and proposes the next arm targets
(teacher forcing: its LSTM state carries over from tick to tick, but its commands are not sent);
the expert's command of that tick is the reference. Two baselines propose from the joints alone:
*stand still* (the present joints, q_t) and *constant velocity* (q_t + (q_t - q_{t-1})). A model
that errs more than standing still has not learnt the motion, only roughly where the arm is.

Per bag state and arm joint, in mrad, over the ticks from ``skip`` on (default: the policy's
warm-up, 0 ticks; a policy with a warm-up never executes its first predictions, from a zero LSTM
state, and ``--skip`` leaves them out):
- ``error``: the mean |error| over all ticks of all trials;
- ``bias``: the mean over trials of |the trial's mean signed error|: what lasts a whole trial;
- ``spread``: the mean over trials of the standard deviation of the error within the trial: the
  tick-to-tick part. (error^2 ~ bias^2 + spread^2 per trial.)
- ``pace`` (the model's only): how far its steps go along the expert's, 1 at the demonstrations'
  pace. Per second of a trial (20 ticks), the model's steps (proposal - q_t) summed, projected on
  the sum of the expert's steps (command - q_t): (sum_m . sum_e) / |sum_e|^2; the mean over the
  seconds of all trials (each second counts as the clock does: summed over a whole trial, the
  fast turning of state (ii)'s first 2 s would outweigh the pull). A model that errs little may
  still be slow: at 0.9 the arm runs a tenth behind the demonstrations and a state-(ii) trial,
  whose demos take 8.6 of its 10 s, times out.

Beside the joints, the model's other predictions on the same trials, per state: the one-tick-ahead
errors of its predicted image (grey levels), tactility (N) and attention points (px), each beside
copying the present observation and (image, tactility) the trial's mean (zipdpl/predictions.py),
over every tick of the trials (``skip`` is for the commands only).

``--hold-frame`` asks what the commands take from the wrist camera: the policy sees the trial's
first frame at every tick (the joints and tactility as they come; the expert acts on the real
scene, so the references are the same). A model whose pace and errors do not change steers by
its joints and touch alone. (The predictions are then still compared with the real next
observations.)

The seeds default to the selection seeds (2000-...), never the demos' (0-35) nor the evaluation's
(1000-1029). ``fit`` returns a dict: per state and "all", for "model", "stand_still" and
"constant_velocity", the per-joint lists and their means, the model's ``pace``, and under
"prediction" {modality: {predictor: mean error}}.
"""

import argparse
import json
import sys
from types import SimpleNamespace

import numpy as np

from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.predictions import as_numpy, format_predictions, pool, prediction_errors
from zipdpl.sim.bag_states import BAG_STATES, check_states

DEFAULT_SEED = 2000  # the selection seeds
DEFAULT_TRIALS = 5  # per bag state
PREDICTORS = ("model", "stand_still", "constant_velocity")
PACE_TICKS = 20  # one second at 20 Hz: the part of a trial over which ``pace`` sums the steps


def trial_errors(env, policy, seed: int, bag_state: str, hold_frame: bool = False) -> dict:
    """One expert trial, the policy teacher-forced on it: {predictor: (T, 7) signed errors in rad},
    one row per tick (the proposal for that tick minus the expert's command), and under
    "prediction" the one-tick-ahead errors of the model's predicted image, tactility and attention
    points beside their baselines (``zipdpl.predictions.prediction_errors`` over the trial).
    ``hold_frame``: the policy sees the trial's first wrist frame at every tick (module
    docstring)."""
    import torch

    from zipdpl.sim.expert import ScriptedExpert
    from zipdpl.sim.rollout import run_episode

    proposals, previous = [], []  # what each predictor proposed before the next command
    errors = {k: [] for k in PREDICTORS}
    seen = {"image": [], "tactile": [], "outputs": []}  # per tick: the observations, outputs
    first = []  # with hold_frame: the trial's first frame, which the policy sees throughout
    b, use_tactile = policy.bounds, policy.model.cfg.use_tactile
    policy.reset()

    def on_tick(tick, obs, info, action):
        if action is not None:  # the expert's command for this tick: the reference
            a = np.asarray(action[:7], np.float64)
            for k, p in zip(PREDICTORS, proposals[-1], strict=True):
                errors[k].append(p - a)
        seen["image"].append(b.scale_image(obs["image"]))  # (3, H, W), every tick's frame
        if use_tactile:  # the reading itself (not clipped to the scaling's range)
            seen["tactile"].append(b.scale_tactile(obs["tactile"]))  # (6, 4, 4)
        if hold_frame:
            if not first:
                first.append(np.array(obs["image"]))  # a copy: the renderer may reuse its buffer
            obs = {**obs, "image": first[0]}
        model = np.asarray(policy.act(obs)[:7], np.float64)
        seen["outputs"].append(policy.output)  # the last frame's too: its attention points
        if info["done"]:
            return
        q = np.asarray(obs["joints"][:7], np.float64)
        q_prev = previous[-1] if previous else q
        proposals.append((model, q, q + (q - q_prev)))
        previous.append(q)

    run_episode(env, ScriptedExpert(env), seed, bag_state, on_tick=on_tick)
    res = {k: np.array(v) for k, v in errors.items()}
    outs = seen["outputs"]  # one per frame; the last frame's predictions are compared with none

    def stacked(name):  # the outputs' ``name`` over the trial: (1, T, ...)
        return torch.stack([getattr(o, name)[0] for o in outs])[None]

    out = SimpleNamespace(
        image=stacked("image"),
        tactile=stacked("tactile") if use_tactile else None,
        points=stacked("points"),
        predicted_points=stacked("predicted_points"),
        # not in the paper: a second head's image and points, where the model has them
        step_image=stacked("step_image") if outs[0].step_image is not None else None,
        step_points=stacked("step_points") if outs[0].step_points is not None else None,
    )
    image = torch.stack(seen["image"])[None]  # (1, T, 3, H, W)
    tactile = torch.stack(seen["tactile"])[None] if use_tactile else None
    res["prediction"] = prediction_errors(out, image, tactile, b.tactile_hi - b.tactile_lo)
    return res


def summarise(trials: list[dict], skip: int) -> dict:
    """Per predictor: error, bias and spread per joint (mrad) over ``trials`` (``trial_errors``'
    dicts), from tick ``skip`` on; each with its mean over the 7 joints."""
    out = {}
    for k in PREDICTORS:
        per_trial = [t[k][skip:] for t in trials if len(t[k]) > skip]  # (T_i, 7) each
        if not per_trial:
            raise ValueError(f"skip: {skip} ticks leave no tick of any trial to measure")
        e = np.concatenate(per_trial)
        stats = {
            "error": np.abs(e).mean(0),
            "bias": np.mean([np.abs(x.mean(0)) for x in per_trial], 0),
            "spread": np.mean([x.std(0) for x in per_trial], 0),
        }
        out[k] = {
            name: {"joints": (1000 * v).round(3).tolist(), "mean": round(float(1000 * v.mean()), 3)}
            for name, v in stats.items()
        }
    # the steps from q_t: the expert's is -(stand still's error), the model's its error minus that
    paces = []
    for t in trials:
        expert = -t["stand_still"][skip:]  # (T, 7)
        model = t["model"][skip:] - t["stand_still"][skip:]
        for i in range(0, len(expert) - PACE_TICKS // 2 + 1, PACE_TICKS):  # a last part >= 0.5 s
            e, m = expert[i : i + PACE_TICKS].sum(0), model[i : i + PACE_TICKS].sum(0)
            paces.append(float(m @ e / max(float(e @ e), 1e-18)))
    # None where no half second is left after ``skip`` (JSON has no NaN)
    out["model"]["pace"] = round(float(np.mean(paces)), 4) if paces else None
    return out


def fit(
    checkpoint,
    seed: int = DEFAULT_SEED,
    trials: int = DEFAULT_TRIALS,
    states=BAG_STATES,
    skip: int | None = None,
    hold_frame: bool = False,
) -> dict:
    """The teacher-forced command error of ``checkpoint`` (a path or a loaded checkpoint) on
    ``trials`` expert trials per state from ``seed`` (module docstring). ``skip``: ticks left out
    at the start (default: the policy's warm-up); ``hold_frame``: the policy sees each trial's
    first frame throughout."""
    import torch

    from zipdpl.checkpoint import as_checkpoint, checkpoint_name
    from zipdpl.policy import WARMUP_TICKS, Policy
    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.env import EPISODE_TICKS

    check_int("seed", seed, 0)
    check_int("trials", trials, 1)
    skip = WARMUP_TICKS if skip is None else check_int("skip", skip, 0)
    if skip >= EPISODE_TICKS:  # before the trials: no trial is longer
        raise ValueError(f"skip: expected fewer than a trial's {EPISODE_TICKS} ticks, got {skip}")
    states = check_states(states)
    ckpt, name = as_checkpoint(checkpoint)
    seeds = list(range(seed, seed + trials))
    overlap = sorted(set(seeds) & set(ckpt.get("demo_seeds", [])))
    if overlap:
        raise ValueError(
            f"seeds {seeds[0]}..{seeds[-1]} overlap the checkpoint's demonstration seeds "
            f"({overlap[:5]}): choose another --seed (the selection seeds start at 2000)"
        )
    # the policy proposes from every observation; its warm-up would only copy the joints
    policy = Policy.from_checkpoint(ckpt, keep_history=False, warmup_ticks=0, path=name)
    env = UnzipEnv()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the evaluation's workers run
    try:
        by_state = {
            st: [trial_errors(env, policy, s, st, hold_frame) for s in seeds] for st in states
        }
    finally:
        torch.set_num_threads(threads)
        env.close()
    groups = {**by_state, "all": [t for ts in by_state.values() for t in ts]}
    res = {st: summarise(ts, skip) for st, ts in groups.items()}
    for st, ts in groups.items():  # every pair (t, t+1) of the trials, the first ticks too
        res[st]["prediction"] = as_numpy(pool([t["prediction"] for t in ts]))
    return {
        "checkpoint": checkpoint_name(ckpt),
        "variant": ckpt["variant"],
        "epoch": ckpt["epoch"],
        "seeds": [seeds[0], seeds[-1]],
        "skip": skip,
        "hold_frame": hold_frame,
        "states": res,
    }


def format_fit(res: dict) -> str:
    """The fit as Markdown: per state, the mean |error| per joint of each predictor, its bias and
    spread, and the model's pace."""
    lines = [
        f"Teacher-forced command error of {res['checkpoint']} (epoch {res['epoch']}) on the "
        f"expert's trials, seeds {res['seeds'][0]}-{res['seeds'][1]} per state, from tick "
        f"{res['skip']} on; mrad"
        + ("; the policy saw each trial's first frame throughout" if res.get("hold_frame") else ""),
        "",
        "| state | predictor | "
        + " | ".join(f"j{j}" for j in range(1, 8))
        + " | mean | bias | spread |",
        "|---" * 12 + "|",
    ]
    for st, block in res["states"].items():
        for k in PREDICTORS:
            b = block[k]
            cells = " | ".join(f"{v:.1f}" for v in b["error"]["joints"])
            lines.append(
                f"| {st if st == 'all' else f'({st})'} | {k.replace('_', ' ')} | {cells} | "
                f"{b['error']['mean']:.1f} | {b['bias']['mean']:.1f} | {b['spread']['mean']:.1f} |"
            )
    m, s = res["states"]["all"]["model"], res["states"]["all"]["stand_still"]
    paces = ", ".join(
        f"{st if st == 'all' else f'({st})'} "
        + ("-" if b["model"]["pace"] is None else f"{b['model']['pace']:.2f}")
        for st, b in res["states"].items()
    )
    lines += [
        "",
        f"pace of the model's steps along the expert's (1: the demonstrations'): {paces}",
        f"model / stand still, all states: {m['error']['mean'] / s['error']['mean']:.2f} "
        "(below 0.5: the fit the closed-loop issue asks for)",
        "",
        "One-tick-ahead predictions (the prediction at t against the observation at t+1), beside "
        "copying the present observation and the trial's mean (zipdpl/predictions.py):",
        "",
        *format_predictions({st: b["prediction"] for st, b in res["states"].items()}),
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl fit", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True, help="a checkpoint (run or released)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="first trial seed (%(default)s)")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS, help="trials per bag state")
    p.add_argument("--states", default=",".join(BAG_STATES), help="e.g. i,iii (default all)")
    p.add_argument("--skip", type=int, default=None, help="ticks left out (default: the warm-up)")
    p.add_argument(
        "--hold-frame",
        action="store_true",
        help="the policy sees each trial's first wrist frame throughout: what the commands take "
        "from the camera",
    )
    p.add_argument("--json", default=None, help="write the figures here (JSON)")
    a = p.parse_args(argv)
    try:
        if a.json:  # before the trials, not after them
            from zipdpl.atomic import check_distinct, check_writable

            check_writable("--json", a.json)
            check_distinct({"--json": a.json}, {"--checkpoint": a.checkpoint})
        res = fit(
            a.checkpoint,
            seed=a.seed,
            trials=a.trials,
            states=a.states.split(","),
            skip=a.skip,
            hold_frame=a.hold_frame,
        )
    except (ValueError, FileNotFoundError) as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print(format_fit(res))
    if a.json:
        from zipdpl.atomic import write_text

        write_text(a.json, json.dumps(res, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
