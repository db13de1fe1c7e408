"""Blended rollouts: the scripted expert corrects a trained policy on the policy's own states.

Not in the paper, measured and not adopted (docs/research-log.md, "Expert corrections on the model's
own states (DAgger)"): a remedy for what docs/results.md found. The 36 demonstrations come from a
scripted expert that never errs, so they show no recoveries; the trained model's small errors take
it, closed loop, to states no demo visits (the puller tilted in the grasp, the slider pushed
sideways), and it drops or jams. DAgger (Ross, Gordon and Bagnell, "A reduction of imitation
learning and structured prediction to no-regret online learning", AISTATS 2011) labels the learner's
own states with the expert's actions; its first rounds mix the two, the expert's share being beta.
Here the mix is per tick, on the command:

    a_t = (1 - beta) * policy_t + beta * expert_t        (8,) joint targets, rad / m

Both see the same simulator state every tick (the expert its privileged state, the policy the
observation); the robot is sent a_t. The rollout is saved as a demo (zipdpl/data.py) whose
joint labels are the expert's, as in DAgger (``labels="expert"``, the default): the demo's
``joints_target`` at t + 1 holds the arm joints that the expert's plan asks for at tick t (its
inverse kinematics, before the velocity feed-forward it adds to its commands), and the measured
gripper opening. ``python -m zipdpl train`` then learns, on the states the policy reached, to
predict what the expert would do there. With ``labels="executed"`` no labels are stored and the
model learns the next measured joints, which follow the blend a_t (tried first: it learns the
old policy's errors too, with weight 1 - beta; docs/results.md).

    python -m zipdpl blend --checkpoint data/sample/checkpoints/D.pt --beta 0.5 --n 36 \\
        --seed 3000 --out data/blend

Bag states in equal shares (i, ii, iii, ...), rollout k on seed ``seed + k``. A rollout that drops
the puller is not kept (the expert's plan keeps the grasp it started with, which then is gone);
the others are, successful or timed out, padded to 200 ticks like the expert's demos. Seeds:
choose them apart from the demos' (0 up), the evaluation's (1000 up) and the selection seeds
(2000 up); ``evaluate`` refuses seeds a checkpoint was trained on.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from zipdpl.atomic import check_folder
from zipdpl.checks import check_int, check_number, check_seed
from zipdpl.cli import as_flag, parser_flags
from zipdpl.data import save_demo
from zipdpl.policy import Policy
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.collect import demo_fields
from zipdpl.sim.env import UnzipEnv
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode

LABELS = ("expert", "executed")


def _check_beta(beta):
    check_number("beta", beta, 0, 1, hi_open=False, what="the expert's share")


def _check_labels(labels):
    if labels not in LABELS:
        raise ValueError(f"labels: expected one of {LABELS}, got {labels!r}")


class Blend:
    """``act(obs)`` = (1 - beta) * policy.act(obs) + beta * expert.act(obs); both step every tick
    (each keeps its own state: the LSTM's, the expert's plan)."""

    def __init__(self, policy, expert, beta: float):
        _check_beta(beta)
        self.policy, self.expert, self.beta = policy, expert, float(beta)
        self.plans: list[np.ndarray] = []  # per tick: (7,) the expert's planned arm joints

    def reset(self):
        self.plans = []
        if hasattr(self.policy, "reset"):
            self.policy.reset()
        if hasattr(self.expert, "reset"):
            self.expert.reset()

    def act(self, obs) -> np.ndarray:
        a_expert = np.asarray(self.expert.act(obs), np.float32)  # (8,)
        self.plans.append(np.asarray(self.expert.q_cmd, np.float32).copy())  # (7,) before lead
        a_policy = np.asarray(self.policy.act(obs), np.float32)  # (8,)
        return ((1.0 - self.beta) * a_policy + self.beta * a_expert).astype(np.float32)


def blended_rollout(
    env: UnzipEnv, policy, seed: int, bag_state: str, beta: float, labels: str = "expert"
) -> dict:
    """One blended trial; returns ``run_episode``'s summary with ``demo`` (the demo-file fields,
    with the expert's labels unless ``labels="executed"``) added, or ``demo`` None where the
    puller was dropped."""
    _check_labels(labels)
    blend = Blend(policy, ScriptedExpert(env), beta)
    r = run_episode(env, blend, seed, bag_state, record=True)
    r["demo"] = None
    if not r["dropped"]:
        demo = demo_fields(r)  # padded: after the end the robot holds still, as in the demos
        if labels == "expert":
            target = demo["joints"].copy()  # (T, 8); t = 0 and the held ticks: the joints
            n = min(len(blend.plans), len(target) - 1)
            target[1 : n + 1, :7] = np.stack(blend.plans[:n])  # tick t's plan labels t + 1
            demo["joints_target"] = target
        r["demo"] = demo
    del r["frames"]
    return r


def collect_blended(
    checkpoint,
    n: int,
    out,
    seed: int,
    beta: float,
    labels: str = "expert",
    progress_bar: bool = True,
) -> list[dict]:
    """``n`` blended rollouts of ``checkpoint``'s policy into ``out``; returns their summaries
    (``path`` None for a dropped one, which is not written)."""
    _check_beta(beta)  # before any work
    _check_labels(labels)
    policy = Policy.from_checkpoint(checkpoint, keep_history=False)

    def rollout(env, s, state):
        return blended_rollout(env, policy, s, state, beta, labels)

    return save_rollouts(rollout, n, out, seed, "blend", progress_bar)


def save_rollouts(rollout, n: int, out, seed: int, prefix: str, progress_bar: bool = True):
    """Rollout k = ``rollout(env, seed + k, bag state k)`` for k < ``n``, bag states in turn; each
    kept ``demo`` is written to ``out/{prefix}_{k:03d}_{state}_seed{seed + k}.npz``. Returns the
    summaries, with ``path`` (None for a dropped rollout)."""
    check_int("n", n, 1, what="(rollouts)")
    check_seed("--seed", seed, n)  # before the folder is made or any rollout runs
    out = check_folder("--out", out)
    out.mkdir(parents=True, exist_ok=True)
    env = UnzipEnv()
    rows = []
    for k in tqdm(range(n), desc=f"{prefix} rollouts", disable=not progress_bar):
        state, s = BAG_STATES[k % len(BAG_STATES)], seed + k
        r = rollout(env, s, state)
        demo = r.pop("demo")
        r["path"] = None
        if demo is not None:
            r["path"] = str(save_demo(out / f"{prefix}_{k:03d}_{state}_seed{s}.npz", **demo))
        rows.append(r)
    env.close()
    return rows


def print_summary(rows: list[dict], out, t0: float):
    """Per bag state: opened and dropped; then how many were written where, and the time."""
    for state in BAG_STATES:
        rs = [r for r in rows if r["bag_state"] == state]
        print(
            f"state ({state}): {sum(r['success'] for r in rs)} of {len(rs)} opened, "
            f"{sum(r['dropped'] for r in rs)} dropped (not kept)"
        )
    kept = sum(r["path"] is not None for r in rows)
    print(f"wrote {kept} rollouts to {out} in {time.time() - t0:.0f} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl blend", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True, help="the trained policy's checkpoint (.pt)")
    p.add_argument("--beta", type=float, default=0.5, help="the expert's share of each command")
    p.add_argument("--n", type=int, default=36, help="number of rollouts (bag states in turn)")
    p.add_argument("--seed", type=int, default=3000, help="seed of the first rollout")
    p.add_argument("--out", type=Path, default=Path("data/blend"), help="output folder")
    p.add_argument(
        "--labels",
        choices=LABELS,
        default="expert",
        help="joint labels: the expert's plan (default), or the executed blend's next joints",
    )
    a = p.parse_args(argv)
    t = time.time()
    try:
        rows = collect_blended(a.checkpoint, a.n, a.out, a.seed, a.beta, a.labels)
    except ValueError as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print_summary(rows, a.out, t)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
