"""Record demonstrations with the scripted expert (the paper's 36 taught patterns, Sec. IV-C).

    python -m zipdpl collect --n 36 --out data/demos --seed 0      # (or python -m
    zipdpl.sim.collect)

Bag states in equal shares (i, ii, iii, i, ii, iii, ...), each demo on its own seed (seed, seed + 1,
...), randomised as in bag_states.py. Every demo is 200 ticks (10 s at 20 Hz): when the expert opens
the zipper early the episode ends with success, and the last frame is held for the remaining ticks
(the robot stands still with the bag open), so that every sequence has the paper's fixed length.
Only successful demos are kept: a failed seed is skipped and the next seed is tried. Files are
``demo_{k:03d}_{state}_seed{seed}.npz`` (format: zipdpl/data.py).

While it runs, the folder holds ``COLLECTING`` (the command's n and seed), and no training reads a
folder that holds it (zipdpl/data.py). The same command continues an interrupted collect: the
demos that a collect with the same seed wrote are kept (so it also does nothing where they are
all there, and adds to a shorter collect's). A folder of other demos is refused, not mixed.
"""

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from zipdpl.atomic import check_folder, write_text
from zipdpl.checks import check_int, check_seed
from zipdpl.cli import as_flag, parser_flags
from zipdpl.data import COLLECTING, demo_files, save_demo
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.env import EPISODE_TICKS, SCENE_VERSION, UnzipEnv
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode


def record_demo(env: UnzipEnv, seed: int, bag_state: str) -> dict | None:
    """One expert demonstration, padded to 200 ticks; None if the expert failed on this seed."""
    r = run_episode(env, ScriptedExpert(env), seed, bag_state, record=True)
    if not r["success"]:
        return None
    return demo_fields(r)


def demo_fields(r: dict) -> dict:
    """The demo-file fields (zipdpl/data.py) of a recorded episode (``run_episode(...,
    record=True)``), padded to 200 ticks by holding the last frame."""
    f = dict(r["frames"])
    f["action"] = f["action"] + f["action"][-1:]  # the target after the last tick: hold still
    fields = {k: np.asarray(v) for k, v in f.items()}
    n = len(fields["image"])
    if n < EPISODE_TICKS:  # ended early (success): hold the final frame
        pad = EPISODE_TICKS - n
        fields = {k: np.concatenate([v, np.repeat(v[-1:], pad, axis=0)]) for k, v in fields.items()}
    fields = {k: v[:EPISODE_TICKS] for k, v in fields.items()}
    return {
        "image": fields["image"].astype(np.uint8),
        "tactile": fields["tactile"].astype(np.float32),
        "joints": fields["joints"].astype(np.float32),
        "action": fields["action"].astype(np.float32),
        "load": fields["load"].astype(np.float32),
        "progress": fields["progress"].astype(np.float32),
        "bag_state": r["bag_state"],
        "seed": int(r["seed"]),
        "success": bool(r["success"]),
        "final_progress": float(r["progress"]),
        "scene_version": SCENE_VERSION,
    }


MAX_TRIES = 3  # seeds tried in a row for one demo before the expert is declared broken
DEMO_NAME = re.compile(r"demo_(\d{3})_(i|ii|iii)_seed(\d+)\.npz")


def _kept_demos(out: Path, n: int, seed: int) -> list[tuple[Path, int]]:
    """The demos that ``collect(n, out, seed)`` keeps in ``out``, (path, seed) for k = 0, 1, ...:
    those an earlier collect with the same ``seed`` wrote (an interrupted one, or a shorter one:
    the same episodes, as the expert and the simulator are deterministic); [] for a new or empty
    folder. Other demos are refused: a folder of another collection, or of demos from elsewhere,
    is not added to."""
    files = demo_files(out)[0] if out.is_dir() else []
    kept, last = [], seed - 1
    for k, path in enumerate(files):
        m = DEMO_NAME.fullmatch(path.name)
        if not m or int(m[1]) != k or m[2] != BAG_STATES[k % len(BAG_STATES)]:
            break
        if not last < int(m[3]) <= last + MAX_TRIES:  # the seed after the last, or a retry
            break
        last = int(m[3])
        kept.append((path, last))
    if len(kept) < len(files):
        raise ValueError(
            f"out: {out} holds {len(files)} demo file(s) ({files[0].name}, ...) that are not "
            f"those of a collect with --seed {seed}; expected an empty or new folder (new demos "
            "would be mixed with these)"
        )
    if len(kept) > n:
        raise ValueError(
            f"out: {out} holds {len(kept)} demos of a collect with --seed {seed}, more than --n "
            f"{n}; expected --n {len(kept)} or more, or another folder"
        )
    return kept


def collect(
    n: int, out: Path, seed: int = 0, max_tries: int = MAX_TRIES, progress_bar: bool = True
):
    """Record ``n`` successful demos into ``out``; returns the list of written paths. The
    arguments are checked before the first episode (the seeds: up to ``n * max_tries`` of them)."""
    check_int("n", n, 1, what="demos")
    check_int("max_tries", max_tries, 1)
    check_seed("seed", seed, n * max_tries)
    out = check_folder("out", out)
    kept = _kept_demos(out, n, seed)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / COLLECTING, json.dumps({"n": n, "seed": seed}))
    paths = [p for p, _ in kept]
    next_seed = kept[-1][1] + 1 if kept else seed
    if kept:
        print(f"{out}: kept the {len(kept)} demos written before, {n - len(kept)} to go")
    env = UnzipEnv()
    bar = tqdm(total=n, initial=len(kept), desc="demos", disable=not progress_bar)
    for k in range(len(kept), n):
        state = BAG_STATES[k % len(BAG_STATES)]
        for _ in range(max_tries):
            s, next_seed = next_seed, next_seed + 1
            demo = record_demo(env, s, state)
            if demo is not None:
                break
            bar.write(f"seed {s} (state {state}): expert failed, skipped")
        else:
            raise RuntimeError(f"the expert failed {max_tries} seeds in a row in state {state}")
        paths.append(save_demo(out / f"demo_{k:03d}_{state}_seed{s}.npz", **demo))
        bar.update(1)
    bar.close()
    env.close()
    (out / COLLECTING).unlink()  # complete: the folder is demos
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl collect", description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=36, help="number of demos (bag states in equal shares)")
    p.add_argument("--out", type=Path, default=Path("data/demos"), help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of the first demo")
    a = p.parse_args(argv)
    t = time.time()
    try:  # collect refuses its arguments before the first episode; named here as the flags
        paths = collect(a.n, a.out, a.seed)
    except ValueError as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print(f"wrote {len(paths)} demos to {a.out} in {time.time() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
