"""Speed of the simulator: a 10-s episode (200 ticks) with the 64x64 render and tactile readout.

    python -m zipdpl bench sim            # (or python -m zipdpl.sim.bench)
    python -m zipdpl bench sim --episodes 5

Runs episodes with a fixed action (hold the home pose, so only the simulator is timed, not a policy)
and prints the wall time per episode, ticks/s, the real-time factor and the physics timestep. The
target is <= 2 s per episode on one core (>= 5x real time). Set OMP_NUM_THREADS=1 to
measure one core. For the expert's success figures see ``python -m zipdpl.sim.report``.
"""

import argparse
import sys
import time

import mujoco
import numpy as np

from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.sim.env import CONTROL_HZ, EPISODE_TICKS, UnzipEnv


def _episodes(env, episodes, bag_state):
    times = []
    for e in range(episodes):
        obs, _ = env.reset(seed=e, options={"bag_state": bag_state})
        a = obs["joints"].copy()
        a[7] = 0.0
        t = time.perf_counter()
        for _ in range(EPISODE_TICKS):
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def bench(episodes: int = 3, bag_state: str = "i", frames: int = 200) -> dict:
    """Episode time with the 64x64 wrist render and without it (the render replaced by a fixed
    image, so physics, tactility and the zipper are left), and the render alone per frame."""
    check_int("episodes", episodes)
    check_int("frames", frames)
    env = UnzipEnv()
    ep = _episodes(env, episodes, bag_state)
    env.render_view("wrist", env.image_size)  # warm-up
    t = time.perf_counter()
    for _ in range(frames):
        env.render_view("wrist", env.image_size)
    render_ms = 1e3 * (time.perf_counter() - t) / frames
    still = env.render_view("wrist", env.image_size)
    env.render_view = lambda camera="wrist", size=256: still  # benchmark only: no rendering
    ep_no_render = _episodes(env, episodes, bag_state)
    dt = env.model.opt.timestep
    steps_phys = EPISODE_TICKS * env.n_substeps
    del env.render_view
    env.close()
    return {
        "episode_s": ep,
        "ticks_per_s": EPISODE_TICKS / ep,
        "real_time_factor": EPISODE_TICKS / CONTROL_HZ / ep,
        "episode_no_render_s": ep_no_render,
        "ticks_per_s_no_render": EPISODE_TICKS / ep_no_render,
        "real_time_factor_no_render": EPISODE_TICKS / CONTROL_HZ / ep_no_render,
        "render_ms": render_ms,
        "timestep": dt,
        "physics_steps": steps_phys,
        "mujoco": mujoco.__version__,
    }


def print_report(r: dict, episodes: int) -> None:
    print(
        f"episode (200 ticks, 64x64 render + tactile): {r['episode_s']:.2f} s "
        f"(median of {episodes})"
    )
    print(f"ticks/s: {r['ticks_per_s']:.0f}   real-time factor: {r['real_time_factor']:.1f}x")
    print(
        f"without rendering: {r['episode_no_render_s']:.2f} s per episode, "
        f"{r['ticks_per_s_no_render']:.0f} ticks/s, "
        f"real-time factor {r['real_time_factor_no_render']:.1f}x"
    )
    print(f"render of one 64x64 wrist frame: {r['render_ms']:.2f} ms")
    print(
        f"physics timestep: {r['timestep'] * 1000:.1f} ms "
        f"({r['physics_steps']} steps per episode), "
        f"mujoco {r['mujoco']}"
    )
    print(
        "target: <= 2 s per episode on one core"
        + (" (met)" if r["episode_s"] <= 2 else " (NOT met)")
    )


def run(argv: list[str] | None = None) -> dict:
    """``bench sim``'s flags read, the benchmark run and printed; returns the figures (``python
    -m zipdpl bench sim --json`` writes them)."""
    p = argparse.ArgumentParser(prog="python -m zipdpl bench", description=__doc__.split("\n")[0])
    p.add_argument("what", nargs="?", default="sim", choices=["sim"], help="what to benchmark")
    p.add_argument("--episodes", type=int, default=3, help="episodes to time (median reported)")
    a = p.parse_args(argv)
    try:
        check_int("--episodes", a.episodes)
    except ValueError as e:
        p.error(as_flag(str(e), parser_flags(p)))
    r = bench(a.episodes)
    print_report(r, a.episodes)
    return r


def main(argv: list[str] | None = None) -> int:
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
