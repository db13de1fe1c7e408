"""Noisy demonstrations that the expert corrects (DART): small errors, and the way back from them.

Not in the paper, measured and not adopted (docs/research-log.md, "Noisy demonstrations that the
expert corrects (DART)"): a remedy for what docs/results.md found. The 36 demonstrations come from a
scripted expert that never errs, so the trained model never sees how to come back from a small error
of its own. DART (Laskey, Lee, Fox, Dragan and Goldberg, "DART: Noise injection for robust imitation
learning", CoRL 2017) injects noise into the demonstrator's commands while it demonstrates, and
labels each state with what the demonstrator would do there. Here:

    a_t = expert_t + n_t,   n_t ~ N(0, noise^2) on each of the 7 arm joints      (8,) rad / m

is sent to the robot (the gripper's target as the expert's), and the demo's ``joints_target`` at
t + 1 holds the expert's plan for tick t: its inverse kinematics for the path, before its velocity
feed-forward, which aims back at the path from wherever the noise pushed the hand. Training on such
demos (``python -m zipdpl train --data`` a folder holding them) therefore learns corrections as
large as the noise, on states just off the expert's path. Unlike DAgger (zipdpl/research/blend.py)
it needs no trained policy, and the corrections stay small.

    python -m zipdpl dart --noise 0.002 --n 36 --seed 4000 --out data/dart

Bag states in equal shares (i, ii, iii, ...), rollout k on seed ``seed + k``, its noise drawn
from a generator seeded with ``seed + k``. A rollout that drops the puller is not kept; the others
are, opened or timed out, padded to 200 ticks. The expert tolerates about 2 mrad of such noise
and fails most trials at 5 mrad (``python -m zipdpl noise``, zipdpl/research/noise.py).

It is a blended rollout (zipdpl/research/blend.py) with beta 0 whose "policy" is the noisy expert:
the robot gets the noisy commands, and the blend's own expert, which sees the same states, gives the
labels.
"""

import argparse
import sys
import time
from functools import partial
from pathlib import Path

from zipdpl.cli import as_flag, parser_flags
from zipdpl.research.blend import blended_rollout, print_summary, save_rollouts
from zipdpl.research.noise import NoisyCommands, check_noise
from zipdpl.sim.env import UnzipEnv
from zipdpl.sim.expert import ScriptedExpert


def dart_rollout(env: UnzipEnv, seed: int, bag_state: str, noise: float) -> dict:
    """One noisy demonstration; ``run_episode``'s summary with ``demo`` (the demo-file fields with
    the expert's labels), or ``demo`` None where the puller was dropped."""
    noisy = NoisyCommands(ScriptedExpert(env), noise, seed)  # n_t, arm only, seeded per rollout
    return blended_rollout(env, noisy, seed, bag_state, beta=0.0)


def collect_dart(n: int, out, seed: int, noise: float, progress_bar: bool = True) -> list[dict]:
    """``n`` noisy demonstrations into ``out``; returns their summaries (``path`` None for a
    dropped one, which is not written)."""
    check_noise(noise)  # before any work
    return save_rollouts(partial(dart_rollout, noise=noise), n, out, seed, "dart", progress_bar)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl dart", description=__doc__.split("\n")[0])
    p.add_argument("--noise", type=float, default=0.002, help="std of the arm noise, rad")
    p.add_argument("--n", type=int, default=36, help="number of rollouts (bag states in turn)")
    p.add_argument("--seed", type=int, default=4000, help="seed of the first rollout")
    p.add_argument("--out", type=Path, default=Path("data/dart"), help="output folder")
    a = p.parse_args(argv)
    t = time.time()
    try:
        rows = collect_dart(a.n, a.out, a.seed, a.noise)
    except ValueError as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print_summary(rows, a.out, t)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
