"""The simulator's measured requirements, over many seeds: the figures of docs/simulation.md.

    python -m zipdpl.sim.report                 # 30 seeds per state (about 5 min on two cores)
    python -m zipdpl.sim.report --seeds 5       # quicker
    python -m zipdpl.sim.report --workers 1     # one core

1. Expert: the scripted expert's success rate per bag state, with its fingertip load (max / mean).
2. Vision-alone ambiguity between (i) and (ii): the first wrist-camera frames of a (i) seed and a
   (ii) seed differ no more than those of two seeds of the same state (mean absolute pixel
   difference over all pairs of different seeds), while the first tactile readings of the two states
   differ (distance of the state means) by more than three times their spread within a state (RMS
   distance of a reading from its state's mean).
3. Feedback is needed: one successful state-(i) expert demonstration, replayed open loop (the same
   joint targets tick by tick), in fresh seeds of each state; and the naive straight pull
   (expert.StraightPull) in each state. Every row also says how the trials ended (rollout.py's
   outcomes: opened, dropped, jammed, stalled, slow).
4. The arm tracks its commands: the measured motion per tick over the commanded step (the target
   sent minus where the arm is), for the expert without its lead (``tracking``); and no MuJoCo
   warning in any episode above.

The tests (tests/sim/test_requirements.py) check the same quantities at a few seeds. How precise
the commands must be (the expert with noisy arm targets) is a study of its own, measured and not a
requirement: ``python -m zipdpl noise`` (zipdpl/research/noise.py).
"""

import argparse
import sys
import time

import mujoco
import numpy as np

from zipdpl.sim.env import LAW_EVERY, UnzipEnv
from zipdpl.sim.expert import ScriptedExpert, StraightPull
from zipdpl.sim.rollout import format_outcomes, outcome_counts, run_episode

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


def _tracking_ratio(q, sent) -> tuple[float, float]:
    """(sum of motion . step, sum of step . step) over the ticks: q (T + 1, 7) the angles at each
    tick, sent (T, 7) the targets sent in each tick."""
    moved = q[1:] - q[:-1]  # (T, 7) rad: the motion in each tick
    step = sent - q[:-1]  # (T, 7) rad: the commanded step
    return float((moved * step).sum()), float((step**2).sum())


def tracking(env, bag_state: str, seeds) -> dict:
    """How closely the arm follows its commands: the least-squares ratio of the measured joint
    motion in a tick to the commanded step (the target sent minus the angles at the tick's start).
    1 reaches every target within its tick; 0.8 covers 80 % of each step.

    ``task``: the expert's trials with its lead switched off (it sends its plan itself), where the
    puller and the zipper push back on the hand; ``free``: the same targets sent again from the
    same start with the pads' contacts switched off, so that nothing resists the arm but its own
    servos (the env's interpolating interface, ``UnzipEnv.arm_controls``, physics only)."""
    m, d = env.model, env.data
    sums = {"task": [0.0, 0.0], "free": [0.0, 0.0]}
    for s in seeds:
        expert = ScriptedExpert(env)
        expert.lead_time = np.zeros(7)
        q, sent = [], []

        def hook(tick, obs, info, action, q=q, sent=sent):
            q.append(np.asarray(obs["joints"][:7], np.float64))
            if action is not None:
                sent.append(np.asarray(action[:7], np.float64))

        run_episode(env, expert, s, bag_state, on_tick=hook)
        num, den = _tracking_ratio(np.array(q), np.array(sent))
        sums["task"][0] += num
        sums["task"][1] += den
        # free: no contact with the puller; the same targets from the same start
        env.reset(seed=s, options={"bag_state": bag_state})
        contype = m.geom_contype[env.taxel_geoms].copy()
        m.geom_contype[env.taxel_geoms] = 0
        try:
            free_q = [d.qpos[env.arm_qadr].copy()]
            for target in sent:
                for ctrl in env.arm_controls(np.clip(target, env.arm_lo, env.arm_hi)):
                    d.ctrl[:7] = ctrl
                    mujoco.mj_step(m, d, LAW_EVERY)
                free_q.append(d.qpos[env.arm_qadr].copy())
        finally:
            m.geom_contype[env.taxel_geoms] = contype
        num, den = _tracking_ratio(np.array(free_q), np.array(sent))
        sums["free"][0] += num
        sums["free"][1] += den
    return {k: num / den for k, (num, den) in sums.items()}


def table_row(name, rs) -> str:
    """One row of the report's table: ``name``, then the success rate, the mean progress, the
    dropped pullers, the mean fingertip loads (max / mean) and the largest load of a successful
    trial, and how the trials ended, over the trials' summaries ``rs``."""
    ok = sum(r["success"] for r in rs)
    top = max((r["load_max"] for r in rs if r["success"]), default=float("nan"))
    return (
        f"| {name} | {ok}/{len(rs)} ({100 * ok / len(rs):.0f} %) | "
        f"{np.mean([r['progress'] for r in rs]):.2f} | {sum(r['dropped'] for r in rs)} | "
        f"{np.mean([r['load_max'] for r in rs]):.1f} / "
        f"{np.mean([r['load_mean'] for r in rs]):.1f} | {top:.1f} | "
        f"{format_outcomes(outcome_counts(rs))} |"
    )


def map_jobs(fn, jobs: list, workers: int):
    """``fn`` over ``jobs`` in order, in ``workers`` spawned processes (a fresh interpreter each, no
    forked threads), or in this one for 1: the local back end of zipdpl/jobs.py. A generator, so
    results come as they are done; a job that raises raises ``zipdpl.jobs.JobsFailed``."""
    from zipdpl.jobs import LocalPool

    yield from LocalPool(workers).map(fn, list(jobs))


def _job(job):
    """One part of the report in a worker: (kind, bag state, seeds) -> (its text or figures, the
    MuJoCo warnings of its trials)."""
    kind, st, seeds = job
    env = UnzipEnv()
    rs = []
    if kind == "expert":
        rs = expert_success(env, st, seeds)
        row = table_row(f"expert, ({st})", rs)
    elif kind == "straight":
        rs = [run_episode(env, StraightPull(env), s, st) for s in seeds]
        row = table_row(f"straight pull 4.5 cm/s, ({st})", rs)
    elif kind == "replay":
        actions, demo_seed = state_i_demo(env)
        rs = replay(env, actions, st, seeds)
        row = table_row(f"replay of (i) demo seed {demo_seed}, ({st})", rs)
    elif kind == "tracking":
        r = tracking(env, st, seeds)
        row = f"  ({st}): in the task {r['task']:.2f}, free (no contact) {r['free']:.2f}"
    elif kind == "ambiguity":
        row = ambiguity(env, seeds)
    env.close()
    return row, sum(r["warnings"] for r in rs)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m zipdpl.sim.report", description=__doc__.split("\n")[0]
    )
    p.add_argument("--seeds", type=int, default=30, help="seeds per bag state (0 .. n-1)")
    p.add_argument("--workers", type=int, default=2, help="processes (one core each)")
    p.add_argument(
        "--tracking-seeds", type=int, default=3, help="seeds per bag state for the tracking figure"
    )
    a = p.parse_args(argv)
    if a.seeds < 2:  # the ambiguity compares pairs of different seeds
        p.error(f"--seeds: expected an integer >= 2, got {a.seeds}")
    if a.workers < 1 or a.tracking_seeds < 1:
        p.error("--workers and --tracking-seeds: expected integers >= 1")
    seeds = list(range(a.seeds))
    states = ("i", "ii", "iii")
    jobs = [(k, st, seeds) for k in ("expert", "straight", "replay") for st in states]
    jobs += [("tracking", st, list(range(a.tracking_seeds))) for st in states]
    jobs += [("ambiguity", None, seeds)]
    t = time.time()
    out = list(map_jobs(_job, jobs, a.workers))
    rows = [row for row, _ in out]
    warnings = sum(w for _, w in out)
    print(f"seeds 0..{a.seeds - 1} per bag state\n")
    print(
        "| policy, bag state | success | mean progress | dropped | load max / mean (N) | "
        "largest load of a success (N) | how the trials ended |"
    )
    print("|---|---|---|---|---|---|---|")
    for row in rows[:9]:
        print(row)
    print(
        f"\ntracking, motion per tick / commanded step (expert without its lead, "
        f"{a.tracking_seeds} seeds per state):"
    )
    for row in rows[9:12]:
        print(row)
    amb = rows[12]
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
    print(f"\nMuJoCo warnings over all episodes: {warnings}")
    print(f"\n{time.time() - t:.0f} s with {a.workers} workers")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
