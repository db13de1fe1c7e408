"""How precise the commands must be: the scripted expert with Gaussian noise on its arm targets.

Not in the paper, and not a change to the method: a measurement of the simulated task, the bar a
controller has to meet. The expert (zipdpl/sim/expert.py) gets Gaussian noise of std STD rad
added to each of its seven arm joint targets, drawn afresh each tick (``NoisyCommands``); the
table gives, per noise level and bag state, the success rate, the mean progress, the dropped
pullers, the fingertip load and how the trials ended. A learnt policy's errors are not
independent from tick to tick, so this is a yardstick, not a prediction. docs/simulation.md ("How
precise the commands must be") holds the measured table of the present simulator.

    python -m zipdpl noise                                      # the study (5, 10, 20 mrad)
    python -m zipdpl noise --noise 0.002 --seeds 1 --states i       # a quick look

Trial k of every state uses seed k (0 .. seeds - 1), and its noise a generator seeded with k.
``NoisyCommands`` also makes the noisy demonstrations of zipdpl/research/dart.py.
"""

import argparse
import sys
import time

import numpy as np

from zipdpl.checks import check_number
from zipdpl.cli import as_flag, parser_flags
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.env import UnzipEnv
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.report import map_jobs, table_row
from zipdpl.sim.rollout import run_episode

STUDY_NOISE = (0.005, 0.01, 0.02)  # rad, the noise levels of the study
STUDY_SEEDS = 30  # trials per bag state in the study


def check_noise(noise):
    """A std of noise in rad must be a finite number >= 0."""
    check_number("noise", noise, 0, what="a std in rad")


class NoisyCommands:
    """``policy``'s arm joint targets plus Gaussian noise of std ``noise`` rad, drawn afresh each
    tick from a generator seeded with ``seed``; the gripper target is left as it is. Used by the
    noise study (``noise_tolerance``) and for noisy demonstrations (zipdpl/research/dart.py)."""

    def __init__(self, policy, noise: float, seed: int):
        check_noise(noise)
        self.policy, self.noise = policy, float(noise)
        self.rng = np.random.default_rng(seed)

    def reset(self):
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def act(self, obs) -> np.ndarray:
        a = np.array(self.policy.act(obs), dtype=np.float32)  # (8,)
        a[:7] += self.rng.normal(0.0, self.noise, 7).astype(np.float32)  # the arm only
        return a


def noise_tolerance(env, stds, bag_state: str, seeds) -> dict:
    """{std: the trials' summaries} for the expert with noisy arm targets (see the docstring);
    the trial on seed s draws its noise from a generator seeded with s."""
    for std in stds:
        check_noise(std)  # before any work
    return {
        std: [
            run_episode(env, NoisyCommands(ScriptedExpert(env), std, s), s, bag_state)
            for s in seeds
        ]
        for std in stds
    }


def _row(job) -> tuple[str, int]:
    """One table row in a worker process: (bag state, std, seeds) -> (the row's text, the number
    of MuJoCo warnings over its episodes)."""
    st, std, seeds = job
    env = UnzipEnv()
    rs = noise_tolerance(env, [std], st, seeds)[std]
    env.close()
    return table_row(f"{1000 * std:g} mrad, ({st})", rs), sum(r["warnings"] for r in rs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl noise", description=__doc__.split("\n")[0])
    p.add_argument(
        "--seeds",
        type=int,
        default=STUDY_SEEDS,
        help="seeds per bag state, 0 .. n-1 (default %(default)s, the logged study's)",
    )
    p.add_argument(
        "--noise",
        type=float,
        nargs="+",
        default=list(STUDY_NOISE),
        metavar="STD",
        help="stds of the noise on the arm targets, rad (default %(default)s, the logged study's)",
    )
    p.add_argument("--states", default=",".join(BAG_STATES), help="e.g. i,iii (default all)")
    p.add_argument("--workers", type=int, default=2, help="processes (one core each)")
    a = p.parse_args(argv)
    states = a.states.split(",")
    bad = [s for s in states if s not in BAG_STATES]
    if bad:
        p.error(f"--states: expected bag states among {BAG_STATES}, got {bad[0]!r}")
    if a.seeds < 1:
        p.error(f"--seeds: expected an integer >= 1, got {a.seeds}")
    try:
        for std in a.noise:
            check_noise(std)
    except ValueError as e:
        p.error(as_flag(str(e), parser_flags(p)))
    if a.workers < 1:
        p.error(f"--workers: expected an integer >= 1, got {a.workers}")
    seeds = list(range(a.seeds))
    t = time.time()
    print(f"seeds 0..{a.seeds - 1} per bag state; noise on the 7 arm targets, each tick\n")
    print(
        "| noise std, bag state | success | mean progress | dropped | load max / mean (N) | "
        "largest load of a success (N) | how the trials ended |"
    )
    print("|---|---|---|---|---|---|---|")
    jobs = [(st, std, seeds) for std in a.noise for st in states]
    warnings = 0
    for row, warned in map_jobs(_row, jobs, a.workers):
        print(row, flush=True)
        warnings += warned
    print(f"\nMuJoCo warnings over all episodes: {warnings}")
    print(f"\n{time.time() - t:.0f} s with {a.workers} workers")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
