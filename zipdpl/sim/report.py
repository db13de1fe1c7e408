"""The simulator's measured requirements, over many seeds: the figures of docs/simulation.md.

    python -m zipdpl.sim.report               # 30 seeds per state (about 6 min on one core)
    python -m zipdpl.sim.report --seeds 5     # quicker

1. Expert: the scripted expert's success rate per bag state, with its fingertip load (max / mean).
2. Vision-alone ambiguity between (i) and (ii): the first wrist-camera frames of a (i) seed and a
   (ii) seed differ no more than those of two seeds of the same state (mean absolute pixel
   difference over all pairs of different seeds), while the first tactile readings of the two states
   differ (distance of the state means) by more than three times their spread within a state (RMS
   distance of a reading from its state's mean).
3. Feedback is needed: one successful state-(i) expert demonstration, replayed open loop (the same
   joint targets tick by tick), in fresh seeds of each state; and the naive straight pull
   (expert.StraightPull) in each state.

The tests (tests/sim/test_requirements.py) check the same quantities at a few seeds. How precise
the commands must be (the expert with noisy arm targets) is a study of its own, measured and not a
requirement: ``python -m zipdpl noise`` (zipdpl/research/noise.py).
"""

import argparse
import sys
import time

import numpy as np

from zipdpl.sim.env import UnzipEnv
from zipdpl.sim.expert import ScriptedExpert, StraightPull
from zipdpl.sim.rollout import run_episode

REPLAY_DEMO_SEED = (
    1000  # the state-(i) demonstration that is replayed (seed outside the test ranges)
)


def expert_success(env, bag_state: str, seeds) -> list[dict]:
    """Roll the scripted expert out on each seed; one summary dict per seed."""
    return [run_episode(env, ScriptedExpert(env), s, bag_state) for s in seeds]


def first_observations(env, bag_state: str, seeds):
    """First wrist frames (n, 64, 64, 3) float and tactile readings (n, 96) of each seed."""
    imgs, tacs = [], []
    for s in seeds:
        obs, _ = env.reset(seed=s, options={"bag_state": bag_state})
        imgs.append(obs["image"].astype(np.float64))
        tacs.append(obs["tactile"].reshape(-1).astype(np.float64))  # (2*4*4*3,) = (96,)
    return np.array(imgs), np.array(tacs)


def _mean_pair_diff(a, b, same: bool) -> float:
    d = [
        np.abs(a[i] - b[j]).mean()
        for i in range(len(a))
        for j in range(len(b))
        if not (same and i == j) and (same or i != j)
    ]
    return float(np.mean(d))


def ambiguity(env, seeds) -> dict:
    """Image and tactile separation of states (i) and (ii) at the first frame (module docstring)."""
    img_i, tac_i = first_observations(env, "i", seeds)
    img_ii, tac_ii = first_observations(env, "ii", seeds)
    within_img = 0.5 * (_mean_pair_diff(img_i, img_i, True) + _mean_pair_diff(img_ii, img_ii, True))
    across_img = _mean_pair_diff(img_i, img_ii, False)
    gap = float(np.linalg.norm(tac_i.mean(0) - tac_ii.mean(0)))
    spread = float(
        np.sqrt(
            0.5
            * (
                ((tac_i - tac_i.mean(0)) ** 2).sum(1).mean()
                + ((tac_ii - tac_ii.mean(0)) ** 2).sum(1).mean()
            )
        )
    )
    return {
        "image_within": within_img,
        "image_across": across_img,
        "image_ratio": across_img / within_img,
        "tactile_gap": gap,
        "tactile_spread": spread,
        "tactile_ratio": gap / spread,
    }


class Replay:
    """Open-loop policy: the recorded joint targets, tick by tick (the last one held)."""

    def __init__(self, env, actions):
        self.env, self.actions = env, list(actions)

    def act(self, obs=None):
        return self.actions[min(self.env.tick, len(self.actions) - 1)]


def state_i_demo(env, seed: int = REPLAY_DEMO_SEED):
    """Joint targets of a successful state-(i) expert demo (first successful seed from ``seed``)."""
    for s in range(seed, seed + 10):
        r = run_episode(env, ScriptedExpert(env), s, "i", record=True)
        if r["success"]:
            return r["frames"]["action"], s
    raise RuntimeError("no successful state-(i) demo in 10 seeds")


def replay(env, actions, bag_state: str, seeds) -> list[dict]:
    return [run_episode(env, Replay(env, actions), s, bag_state) for s in seeds]


def table_row(name, rs) -> str:
    """One row of the report's table: ``name``, then the success rate, the mean progress, the
    dropped pullers and the mean fingertip loads over the trials' summaries ``rs``."""
    ok = sum(r["success"] for r in rs)
    return (
        f"| {name} | {ok}/{len(rs)} ({100 * ok / len(rs):.0f} %) | "
        f"{np.mean([r['progress'] for r in rs]):.2f} | {sum(r['dropped'] for r in rs)} | "
        f"{np.mean([r['load_max'] for r in rs]):.1f} / "
        f"{np.mean([r['load_mean'] for r in rs]):.1f} |"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m zipdpl.sim.report", description=__doc__.split("\n")[0]
    )
    p.add_argument("--seeds", type=int, default=30, help="seeds per bag state (0 .. n-1)")
    a = p.parse_args(argv)
    seeds = range(a.seeds)
    env = UnzipEnv()
    t = time.time()
    print(f"seeds 0..{a.seeds - 1} per bag state\n")
    print("| policy, bag state | success | mean progress | dropped | load max / mean (N) |")
    print("|---|---|---|---|---|")
    for st in ("i", "ii", "iii"):
        print(table_row(f"expert, ({st})", expert_success(env, st, seeds)), flush=True)
    for st in ("i", "ii", "iii"):
        rs = [run_episode(env, StraightPull(env), s, st) for s in seeds]
        print(table_row(f"straight pull 4.5 cm/s, ({st})", rs), flush=True)
    actions, demo_seed = state_i_demo(env)
    for st in ("i", "ii", "iii"):
        print(
            table_row(
                f"replay of (i) demo seed {demo_seed}, ({st})", replay(env, actions, st, seeds)
            ),
            flush=True,
        )
    amb = ambiguity(env, seeds)
    print("\nfirst-frame ambiguity, (i) vs (ii):")
    print(
        f"  wrist image, mean |pixel difference| (0-255): across states {amb['image_across']:.2f}, "
        f"within a state {amb['image_within']:.2f} "
        f"(ratio {amb['image_ratio']:.2f}; requirement <= 1)"
    )
    print(
        f"  tactile: distance of state means {amb['tactile_gap']:.2f} N, spread within a state "
        f"{amb['tactile_spread']:.2f} N (ratio {amb['tactile_ratio']:.1f}; requirement > 3)"
    )
    print(f"\n{time.time() - t:.0f} s")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
