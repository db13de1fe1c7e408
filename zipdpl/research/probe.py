"""What a trained model's representation keeps of the path's bend ahead: linear probes.

    python -m zipdpl probe --checkpoint data/sample/checkpoints/D.pt          # a few minutes
    python -m zipdpl probe --checkpoint CKPT --ahead 0.04 --json out/probe.json

Not in the paper, and not a change to the method: a measurement. In state (iii) the teeth's path
bends 3-6 cm sideways and the fingertips must turn with it; the wrist camera sees the bend (the
yellow teeth curve away in the frame). Does what the model computes from the frame keep it? The
scripted expert runs trials and the policy is teacher-forced on them (as ``python -m zipdpl fit``).
At every tick the probe records, from the policy's model:

- ``points``: the K attention points (2K values), all the LSTM takes from the camera in the paper;
- ``grid``: each attention map's softmax weight summed over a G x G grid of cells (K G^2 values,
  ``zipdpl.attention.grid_sums``: what ``ModelConfig.map_grid`` gives the LSTM);
- ``hidden``: the LSTM's state h_t;
- ``pixels``: the frame itself, averaged over 4 x 4 pixel blocks (16 x 16 x 3 values), the
  yardstick of what the camera shows;

and the simulator's privileged ``bend ahead``: how far the teeth's direction turns (rad, signed)
between the slider and ``ahead`` metres beyond it along the path (0 on a straight path).

For each set of values a ridge regression (standardised inputs, an intercept) is fitted on the
fitting trials (default seeds 0-11 per state), its penalty chosen from ``LAMBDAS`` by leaving
out a third of those trials at a time, and tested on unseen trials (default: the selection
seeds 2000-2009 per state): R^2 (1 - the residual's sum of squares / the target's about its
mean) over all test ticks and over state (iii)'s. A set that does not carry the bend gives R^2
near 0 or below; a probe is linear, so a low R^2 says "not linearly", which is what a linear
layer of the LSTM's input reads first.
"""

import argparse
import json
import sys

import numpy as np

from zipdpl.checks import check_int, check_positive_float
from zipdpl.cli import as_flag, parser_flags
from zipdpl.sim.bag_states import BAG_STATES, check_bag_state

AHEAD = 0.04  # m: the probe's look-ahead along the teeth (about a second of the pull)
LAMBDAS = (0.1, 1.0, 10.0, 100.0, 1e3, 1e4)  # ridge penalties tried (standardised inputs)
FOLDS = 3  # the fitting trials are left out a third at a time to choose the penalty
FEATURES = ("points", "grid", "hidden", "pixels")
BLOCK = 4  # pixels: the frame averaged over BLOCK x BLOCK blocks (64 -> 16)


def heading(frame: np.ndarray) -> float:
    """The yaw (rad) of the teeth's local direction, the first column of a track frame (3, 3)."""
    return float(np.arctan2(frame[1, 0], frame[0, 0]))


def bend_ahead(env, ahead: float = AHEAD) -> float:
    """How far the teeth's direction turns between the slider and ``ahead`` m beyond it (rad)."""
    z, d = env.zipper, env.data
    s = z.slider_s(d)
    turn = heading(z.path.track_frame(s + ahead)) - heading(z.path.track_frame(s))
    return float((turn + np.pi) % (2 * np.pi) - np.pi)


def trial_features(env, policy, seed: int, bag_state: str, grid: int, ahead: float) -> dict:
    """One expert trial, the policy teacher-forced on it: {feature: (T, n) float64} and
    "bend": (T,) rad, one row per tick after the reset."""
    import torch

    from zipdpl.attention import grid_sums
    from zipdpl.sim.expert import ScriptedExpert
    from zipdpl.sim.rollout import run_episode

    rows = {k: [] for k in (*FEATURES, "bend")}
    policy.reset()

    def on_tick(tick, obs, info, action):
        policy.act(obs)
        out = policy.output
        rows["points"].append(out.points[0].reshape(-1).numpy())  # (2K,)
        with torch.no_grad():  # the same frame as the policy scaled it
            w = policy.model.attention_maps(policy.bounds.scale_image(obs["image"])[None])
        rows["grid"].append(grid_sums(w, grid)[0].reshape(-1).numpy())  # (K G^2,)
        rows["hidden"].append(out.state[0].reshape(-1).numpy())  # (hidden,)
        im = np.asarray(obs["image"], np.float64) / 255.0  # (64, 64, 3)
        s = im.shape[0] // BLOCK
        rows["pixels"].append(im.reshape(s, BLOCK, s, BLOCK, 3).mean((1, 3)).reshape(-1))
        rows["bend"].append(bend_ahead(env, ahead))

    run_episode(env, ScriptedExpert(env), seed, bag_state, on_tick=on_tick)
    return {k: np.asarray(v, np.float64) for k, v in rows.items()}


def ridge(x: np.ndarray, y: np.ndarray, lam: float):
    """Ridge regression of y (N,) on x (N, n), inputs standardised by their mean and std over
    x, an unpenalised intercept: returns predict(x_new) -> (M,)."""
    mean, std = x.mean(0), x.std(0)
    std = np.where(std > 1e-9, std, 1.0)  # a constant input is left at 0
    a = (x - mean) / std
    w = np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), a.T @ (y - y.mean()))
    b = float(y.mean())
    return lambda xn: ((xn - mean) / std) @ w + b


def r2(y: np.ndarray, p: np.ndarray) -> float:
    """1 - sum (y - p)^2 / sum (y - mean y)^2."""
    return float(1.0 - ((y - p) ** 2).sum() / ((y - y.mean()) ** 2).sum())


def choose_lambda(xs: list, ys: list, lambdas=LAMBDAS, folds: int = FOLDS) -> float:
    """The penalty of ``lambdas`` with the least squared error on trials left out (trial i in
    fold i % folds), fitted on the others; ``xs``, ``ys``: per trial (T, n) and (T,)."""
    best, best_err = None, np.inf
    for lam in lambdas:
        err = 0.0
        for f in range(folds):
            out = [i for i in range(len(xs)) if i % folds == f]
            keep = [i for i in range(len(xs)) if i % folds != f]
            pred = ridge(
                np.concatenate([xs[i] for i in keep]), np.concatenate([ys[i] for i in keep]), lam
            )
            err += sum(float(((ys[i] - pred(xs[i])) ** 2).sum()) for i in out)
        if err < best_err:
            best, best_err = lam, err
    return best


def readout(fit_trials: list, test_trials: list, feature: str) -> dict:
    """The probe of one feature: its penalty, R^2 on all test ticks and on (iii)'s."""
    xs = [t[feature] for t in fit_trials]
    ys = [t["bend"] for t in fit_trials]
    lam = choose_lambda(xs, ys)
    pred = ridge(np.concatenate(xs), np.concatenate(ys), lam)
    y = np.concatenate([t["bend"] for t in test_trials])
    p = np.concatenate([pred(t[feature]) for t in test_trials])
    iii = np.concatenate([np.full(len(t["bend"]), t["state"] == "iii") for t in test_trials])
    return {
        "values": int(xs[0].shape[1]),
        "lambda": lam,
        "r2": round(r2(y, p), 4),
        "r2_iii": round(r2(y[iii], p[iii]), 4) if iii.any() else None,
    }


def probe(
    checkpoint,
    seed: int = 2000,
    trials: int = 10,
    fit_seed: int = 0,
    fit_trials: int = 12,
    grid: int = 4,
    ahead: float = AHEAD,
    states=BAG_STATES,
) -> dict:
    """The probes of ``checkpoint`` (module docstring): ``fit_trials`` per state of ``states``
    from ``fit_seed`` to fit, ``trials`` per state from ``seed`` to test."""
    import torch

    from zipdpl.checkpoint import as_checkpoint, checkpoint_name
    from zipdpl.policy import Policy
    from zipdpl.sim import UnzipEnv

    for name, v, lo in (("seed", seed, 0), ("fit_seed", fit_seed, 0)):
        check_int(name, v, lo)
    check_int("trials", trials, 1)
    check_int("fit_trials", fit_trials, FOLDS)
    check_int("grid", grid, 1)
    check_positive_float("ahead", ahead)
    states = [check_bag_state(st) for st in states]
    test = set(range(seed, seed + trials))
    if test & set(range(fit_seed, fit_seed + fit_trials)):
        raise ValueError(
            f"the test seeds {seed}..{seed + trials - 1} overlap the fitting seeds "
            f"{fit_seed}..{fit_seed + fit_trials - 1}: choose apart"
        )
    ckpt, _ = as_checkpoint(checkpoint)
    policy = Policy.from_checkpoint(ckpt, keep_history=False, warmup_ticks=0)
    cells = policy.model.feature_size
    if cells % grid:
        raise ValueError(
            f"grid: the attention maps are {cells} x {cells} cells; expected a divisor of "
            f"{cells}, got {grid}"
        )
    env = UnzipEnv()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)

    def run(first, n):
        out = []
        for st in states:
            for s in range(first, first + n):
                out.append({**trial_features(env, policy, s, st, grid, ahead), "state": st})
        return out

    try:
        fitting, testing = run(fit_seed, fit_trials), run(seed, trials)
    finally:
        torch.set_num_threads(threads)
        env.close()
    return {
        "checkpoint": checkpoint_name(ckpt),
        "ahead": ahead,
        "grid": grid,
        "fit_seeds": [fit_seed, fit_seed + fit_trials - 1],
        "test_seeds": [seed, seed + trials - 1],
        "states": list(states),
        "probes": {f: readout(fitting, testing, f) for f in FEATURES},
    }


def format_probe(res: dict) -> str:
    lines = [
        f"{res['checkpoint']}: the bend of the path over the next {res['ahead'] * 100:g} cm, "
        f"read linearly (fitted on seeds {res['fit_seeds'][0]}-{res['fit_seeds'][1]}, tested on "
        f"{res['test_seeds'][0]}-{res['test_seeds'][1]}, states {', '.join(res['states'])})",
        f"{'from':<8}{'values':>8}{'lambda':>9}{'R^2':>8}{'R^2 (iii)':>11}",
    ]
    for f, p in res["probes"].items():
        iii = "-" if p["r2_iii"] is None else f"{p['r2_iii']:.2f}"
        lines.append(f"{f:<8}{p['values']:>8}{p['lambda']:>9g}{p['r2']:>8.2f}{iii:>11}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl probe", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True, help="a checkpoint (run or released)")
    p.add_argument("--seed", type=int, default=2000, help="first test seed (%(default)s)")
    p.add_argument("--trials", type=int, default=10, help="test trials per state (%(default)s)")
    p.add_argument("--fit-seed", type=int, default=0, help="first fitting seed (%(default)s)")
    p.add_argument("--fit-trials", type=int, default=12, help="fitting trials per state")
    p.add_argument("--grid", type=int, default=4, help="cells per side of the maps' grid")
    p.add_argument("--ahead", type=float, default=AHEAD, help="look-ahead in m (%(default)s)")
    p.add_argument("--states", default=",".join(BAG_STATES), help="e.g. iii (default all)")
    p.add_argument("--json", default=None, help="write the figures here (JSON)")
    a = p.parse_args(argv)
    try:
        if a.json:
            from zipdpl.atomic import check_writable

            check_writable("--json", a.json)
        res = probe(
            a.checkpoint,
            a.seed,
            a.trials,
            a.fit_seed,
            a.fit_trials,
            a.grid,
            a.ahead,
            a.states.split(","),
        )
    except (ValueError, FileNotFoundError) as e:
        p.error(as_flag(str(e), parser_flags(p)))
    print(format_probe(res))
    if a.json:
        from zipdpl.atomic import write_text

        write_text(a.json, json.dumps(res, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
