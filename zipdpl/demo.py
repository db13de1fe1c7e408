"""The main job (``make demo``): the shipped model D tries to unzip the bag once in each initial
bag state, and the scripted expert does the same bag beside it.

    python -m zipdpl demo                 # data/sample/checkpoints/D.pt, writes out/demo/
    python -m zipdpl demo --fast          # 20-tick trials (what the tests run)

For each bag state (i), (ii), (iii) it runs one closed-loop trial of the model (``Policy``, 20 Hz,
10 s at most) and one of the scripted expert on the same seed, and prints how each ended
(``zipdpl.sim.rollout``: opened, dropped, jammed, stalled or slow), its progress and fingertip
load. It writes to ``out/demo/``:

- ``unzip.html``: a self-contained meshcat animation of the model's three trials one after another
  (open it in a browser; no server needed);
- ``snapshots_<state>.png``: a figure in the manner of the paper's Fig. "snapshots": (a) the wrist
  images with the current (circle) and predicted (cross) attention points, (b) the predicted images
  of t+1, (c) a view from outside, at several times, and (d) the tactile maps (normal force of
  each finger's 4 x 4 taxels) at the same times;
- ``demo.json``: the summaries of the model's and the expert's trials.

Trial seeds are evaluation seeds (1000 by default), never those of the demonstrations.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from zipdpl.atomic import atomic_path, check_folder, write_text
from zipdpl.checkpoint import SHIPPED
from zipdpl.checks import check_int, check_seed
from zipdpl.cli import as_flag, parser_flags
from zipdpl.fastmode import flag_or_pick
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.env import CONTROL_HZ
from zipdpl.sim.rollout import run_episode

OUTSIDE_EVERY = 5  # ticks between renders of the outside view (0.25 s)
FAST_MAX_TICKS = 20  # trials cut here with --fast or ZIPDPL_FAST=1 (--max-ticks wins)
TACTILE_MAX = 6.0  # N: the top of the tactile maps' colour scale (the 99th percentile of the
# sample demos' taxels: 3-4 N with a lying puller, up to 6 N with a standing one, scene version 2)
OUTCOME_TEXT = {
    "opened": "opened",
    "dropped": "FAILED: dropped, the puller slipped out of the fingers",
    "jammed": "FAILED: jammed, the slider stuck under a misaligned pull",
    "stalled": "FAILED: stalled, the hand stopped pulling the slider",
    "slow": "FAILED: slow, still opening when the time ran out",
}


class _TrialFigureData:
    """``run_episode``'s hook: what the snapshot figure needs, tick by tick."""

    def __init__(self, env):
        self.env = env
        self.rec = {"image": [], "tactile": [], "outside": {}, "load": [], "progress": []}

    def __call__(self, tick, obs, info, action):
        rec = self.rec
        if tick > 0:
            rec["load"].append(info["load"])
            rec["progress"].append(info["progress"])
        if info["done"]:
            return  # the figure shows the observations that the model acted on
        rec["image"].append(obs["image"])
        rec["tactile"].append(obs["tactile"])
        if tick % OUTSIDE_EVERY == 0:
            rec["outside"][tick] = self.env.render_view("birdseye", 160)


def run_trial(env, policy, seed: int, bag_state: str, recorder=None, max_ticks=None) -> dict:
    """One closed-loop trial (``run_episode``) that keeps what the snapshot figure needs, tick by
    tick; ``recorder`` (an ``HtmlRecorder``) gets its frames too. Returns the figure's data with
    ``history`` (the policy's, per tick) and ``summary`` (``run_episode``'s)."""
    data = _TrialFigureData(env)
    hooks = [data] + ([recorder.on_tick] if recorder is not None else [])

    def on_tick(*args):
        for h in hooks:
            h(*args)

    summary = run_episode(env, policy, seed, bag_state, max_ticks=max_ticks, on_tick=on_tick)
    rec = data.rec
    rec["history"] = list(policy.history)
    rec["summary"] = summary
    return rec


def describe(summary: dict) -> str:
    """One line: how a trial ended, its progress, time and fingertip load."""
    return (
        f"{OUTCOME_TEXT[summary['outcome']]}; progress {summary['progress']:.2f} after "
        f"{summary['ticks'] / CONTROL_HZ:.1f} s; load max {summary['load_max']:.1f} N, "
        f"mean {summary['load_mean']:.1f} N"
    )


def snapshot_figure(rec: dict, path=None, columns: int = 5, width: float = 2.1, dpi: int = 100):
    """The paper-style snapshot figure of one trial (see the module docstring); returns the fig.
    ``width``: inches per column; ``dpi``: of the saved file."""
    n = len(rec["image"])
    ticks = sorted({int(round(x)) for x in np.linspace(0, n - 1, columns)})
    outside_ticks = np.array(sorted(rec["outside"]))
    size = (width * len(ticks), width * 4.1)
    if path is not None:  # a file: no pyplot, so a notebook's backend stays as it is
        from matplotlib.figure import Figure

        fig = Figure(figsize=size)
    else:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=size)
    axes = fig.subplots(4, len(ticks), squeeze=False)
    s = rec["image"][0].shape[0]
    for c, t in enumerate(ticks):
        h = rec["history"][t]
        ax = axes[0, c]
        ax.imshow(rec["image"][t])
        p, q = h["points"] * s - 0.5, h["predicted_points"] * s - 0.5  # image units -> pixels
        ax.scatter(p[:, 0], p[:, 1], s=60, facecolors="none", edgecolors="yellow", linewidths=1.5)
        ax.scatter(q[:, 0], q[:, 1], s=50, marker="x", color="red", linewidths=1.5)
        ax.set_title(f"t = {t / 20:.1f} s", fontsize=9)
        axes[1, c].imshow(h["predicted_image"])
        o = outside_ticks[np.argmin(np.abs(outside_ticks - t))]
        axes[2, c].imshow(rec["outside"][int(o)])
        tac = rec["tactile"][t][..., 0]  # (2, 4, 4) normal force, N
        gap = np.full((4, 1), np.nan)
        tactile_image = axes[3, c].imshow(
            np.concatenate([tac[0], gap, tac[1]], axis=1), cmap="viridis", vmin=0, vmax=TACTILE_MAX
        )
        for r in range(4):
            axes[r, c].set_xticks([])
            axes[r, c].set_yticks([])
    labels = [
        "(a) wrist image\n○ current, × predicted",
        "(b) predicted image t+1",
        "(c) outside view",
        "(d) tactility: normal (N)\nleft | right finger",
    ]
    for r, lab in enumerate(labels):
        axes[r, 0].set_ylabel(lab, fontsize=8)
    sm = rec["summary"]
    fig.suptitle(
        f"state ({sm['bag_state']}), seed {sm['seed']}: {sm['outcome']} (progress "
        f"{sm['progress']:.2f}) in {sm['ticks'] / 20:.1f} s, load max {sm['load_max']:.1f} N / "
        f"mean {sm['load_mean']:.1f} N",
        fontsize=10,
    )
    fig.tight_layout()
    bar = fig.colorbar(tactile_image, ax=list(axes[3]), fraction=0.02, pad=0.01)
    bar.set_label("N", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    if path is not None:
        with atomic_path(path, Path(path).suffix) as tmp:  # the format from the name, as asked
            fig.savefig(tmp, dpi=dpi)
    return fig


def demo(
    checkpoint=SHIPPED,
    out="out/demo",
    seed: int = 1000,
    max_ticks: int | None = None,
    html: bool = True,
    warmup_ticks: int | None = None,
) -> dict:
    """Run the model's three trials and the expert's, and write the files; returns
    {"trials": {state: summary}, "expert": {state: summary}, "files": [paths]}."""
    from zipdpl.policy import WARMUP_TICKS, Policy, check_trial_warmup
    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.env import EPISODE_TICKS
    from zipdpl.sim.expert import ScriptedExpert

    check_seed("seed", seed)
    warmup_ticks = WARMUP_TICKS if warmup_ticks is None else warmup_ticks
    check_trial_warmup(warmup_ticks, EPISODE_TICKS)
    out = check_folder("out", out)
    out.mkdir(parents=True, exist_ok=True)
    policy = Policy.from_checkpoint(checkpoint, warmup_ticks=warmup_ticks)
    print(
        f"model {policy.name}; "
        + (
            f"the robot holds still for the first {warmup_ticks} ticks"
            if warmup_ticks
            else "its predictions sent from the first tick (no warm-up)"
        )
    )
    env = UnzipEnv()
    recorder = None
    if html:
        from zipdpl.sim.viewer import HtmlRecorder

        recorder = HtmlRecorder(env, every=2)  # no server: the scene is kept here until saved
    summaries, expert, files = {}, {}, []
    try:
        for state in BAG_STATES:
            t0 = time.time()
            rec = run_trial(env, policy, seed, state, recorder, max_ticks)
            summaries[state] = rec["summary"]
            expert[state] = run_episode(env, ScriptedExpert(env), seed, state, max_ticks=max_ticks)
            print(
                f"state ({state}), seed {seed}  [{time.time() - t0:.1f} s]\n"
                f"  model D: {describe(summaries[state])}\n"
                f"  expert:  {describe(expert[state])}",
                flush=True,
            )
            snapshot_figure(rec, out / f"snapshots_{state}.png")
            files.append(out / f"snapshots_{state}.png")
        if recorder is not None:
            files.append(recorder.save(out / "unzip.html"))
    finally:
        if recorder is not None:
            recorder.close()
        env.close()
    write_text(
        out / "demo.json",
        json.dumps({"checkpoint": str(checkpoint), "trials": summaries, "expert": expert}),
    )
    files.append(out / "demo.json")
    return {"trials": summaries, "expert": expert, "files": files}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl demo", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default=str(SHIPPED), help="default: the shipped model D")
    p.add_argument("--out", default="out/demo", help="output folder")
    p.add_argument("--seed", type=int, default=1000, help="trial seed (each state)")
    p.add_argument("--fast", action="store_true", help="20-tick trials (also: ZIPDPL_FAST=1)")
    p.add_argument(
        "--max-ticks", type=int, default=None, help="cut the trials at this many ticks (wins)"
    )
    p.add_argument("--no-html", action="store_true", help="skip the meshcat animation")
    p.add_argument("--warmup", type=int, default=None, help="ticks held still first (policy.py)")
    a = p.parse_args(argv)
    if a.fast and a.max_ticks is None:
        a.max_ticks = FAST_MAX_TICKS
    max_ticks = flag_or_pick(
        a.max_ticks, None, FAST_MAX_TICKS, "--max-ticks", "trials cut at {} ticks"
    )
    t0 = time.time()
    try:
        check_int("--max-ticks", max_ticks, 1, none=True, what="ticks")
        check_seed("--seed", a.seed)
        check_folder("--out", a.out)
        res = demo(
            a.checkpoint, a.out, a.seed, max_ticks, html=not a.no_html, warmup_ticks=a.warmup
        )
    except ValueError as e:
        flags = parser_flags(p, warmup_ticks="--warmup")
        print(f"zipdpl demo: {as_flag(str(e), flags)}", file=sys.stderr)
        return 2
    ok = sum(s["success"] for s in res["trials"].values())
    ok_expert = sum(s["success"] for s in res["expert"].values())
    cut = f" (trials cut at {max_ticks} ticks)" if max_ticks else ""
    print(
        f"\nmodel D opened {ok} of 3 bags, the expert {ok_expert} of 3{cut}; "
        f"{time.time() - t0:.0f} s. Files:"
    )
    for f in res["files"]:
        print(f"  {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
