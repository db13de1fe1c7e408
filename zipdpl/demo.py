"""The main job (``make demo``): the shipped model D unzips the bag once in each initial bag state.

    python -m zipdpl demo                 # data/sample/checkpoints/D.pt, writes out/demo/
    python -m zipdpl demo --fast          # a 20-tick smoke run (what the tests run)

For each bag state (i), (ii), (iii) it runs one closed-loop trial (``Policy``, 20 Hz, 10 s at most),
prints its progress, success and fingertip load, and writes to ``out/demo/``:

- ``unzip.html``: a self-contained meshcat animation of the three trials one after another (open
  it in a browser; no server needed);
- ``snapshots_<state>.png``: a figure in the manner of the paper's Fig. "snapshots": (a) the wrist
  images with the current (circle) and predicted (cross) attention points, (b) the predicted images
  of t+1, (c) a view from outside, at several times, and (d) the tactile maps (normal force of
  each finger's 4 x 4 taxels) at the same times;
- ``demo.json``: the three trials' summaries.

Trial seeds are evaluation seeds (1000 by default), never those of the demonstrations.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import zipdpl
from zipdpl.atomic import write_text
from zipdpl.sim.bag_states import BAG_STATES

CHECKPOINT = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints" / "D.pt"
OUTSIDE_EVERY = 5  # ticks between renders of the outside view (0.25 s)


def run_trial(
    env, policy, seed: int, bag_state: str, recorder=None, max_ticks=None, record_every: int = 2
) -> dict:
    """One closed-loop trial that keeps what the snapshot figure needs, tick by tick;
    ``recorder`` (an ``HtmlRecorder``) gets a snapshot every ``record_every`` ticks."""
    obs, info = env.reset(seed=seed, options={"bag_state": bag_state})
    policy.reset()
    rec = {"image": [], "tactile": [], "outside": {}, "load": [], "progress": []}
    if recorder is not None:
        recorder.snapshot()
    tick = 0
    while True:
        rec["image"].append(obs["image"])
        rec["tactile"].append(obs["tactile"])
        if tick % OUTSIDE_EVERY == 0:
            rec["outside"][tick] = env.render_view("birdseye", 160)
        obs, _, term, trunc, info = env.step(policy.act(obs))
        tick += 1
        rec["load"].append(info["load"])
        rec["progress"].append(info["progress"])
        if recorder is not None and (tick % record_every == 0 or term or trunc):
            recorder.snapshot()
        if term or trunc or (max_ticks is not None and tick >= max_ticks):
            break
    rec["history"] = list(policy.history)
    rec["summary"] = {
        "bag_state": bag_state,
        "seed": seed,
        "success": bool(info["success"]),
        "progress": float(info["progress"]),
        "dropped": bool(info["dropped"]),
        "ticks": int(info["tick"]),
        "load_max": float(info["load_max"]),
        "load_mean": float(info["load_mean"]),
    }
    return rec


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
        axes[3, c].imshow(
            np.concatenate([tac[0], gap, tac[1]], axis=1), cmap="viridis", vmin=0, vmax=3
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
        f"state ({sm['bag_state']}), seed {sm['seed']}: "
        f"{'unzipped' if sm['success'] else 'failed'} (progress {sm['progress']:.2f}) in "
        f"{sm['ticks'] / 20:.1f} s, load max {sm['load_max']:.1f} N / mean {sm['load_mean']:.1f} N",
        fontsize=10,
    )
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def demo(
    checkpoint=CHECKPOINT,
    out="out/demo",
    seed: int = 1000,
    max_ticks: int | None = None,
    html: bool = True,
    warmup_ticks: int | None = None,
) -> dict:
    """Run the three trials and write the files; returns {state: summary} and the paths."""
    from zipdpl.policy import Policy
    from zipdpl.sim import UnzipEnv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from zipdpl.policy import WARMUP_TICKS

    warmup_ticks = WARMUP_TICKS if warmup_ticks is None else warmup_ticks
    policy = Policy.from_checkpoint(checkpoint, warmup_ticks=warmup_ticks)
    print(f"model {policy.name}; the robot holds still for the first {warmup_ticks} ticks")
    env = UnzipEnv()
    recorder = None
    if html:
        import contextlib
        import io

        from zipdpl.sim.viewer import HtmlRecorder

        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its server's address
            recorder = HtmlRecorder(env, framerate=10)
    summaries, files = {}, []
    for state in BAG_STATES:
        t0 = time.time()
        rec = run_trial(env, policy, seed, state, recorder, max_ticks)
        sm = rec["summary"]
        summaries[state] = sm
        print(
            f"state ({state}): {'unzipped' if sm['success'] else 'FAILED'}, progress "
            f"{sm['progress']:.2f} after {sm['ticks'] / 20:.1f} s; fingertip load max "
            f"{sm['load_max']:.1f} N, mean {sm['load_mean']:.1f} N  [{time.time() - t0:.1f} s]",
            flush=True,
        )
        snapshot_figure(rec, out / f"snapshots_{state}.png")
        files.append(out / f"snapshots_{state}.png")
    if recorder is not None:
        files.append(recorder.save(out / "unzip.html"))
        recorder.close()
    env.close()
    write_text(out / "demo.json", json.dumps({"checkpoint": str(checkpoint), "trials": summaries}))
    files.append(out / "demo.json")
    return {"trials": summaries, "files": files}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl demo", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default=str(CHECKPOINT), help="default: the shipped model D")
    p.add_argument("--out", default="out/demo", help="output folder")
    p.add_argument("--seed", type=int, default=1000, help="trial seed (each state)")
    p.add_argument("--fast", action="store_true", help="20-tick trials (also: ZIPDPL_FAST=1)")
    p.add_argument("--no-html", action="store_true", help="skip the meshcat animation")
    p.add_argument("--warmup", type=int, default=None, help="ticks held still first (policy.py)")
    a = p.parse_args(argv)
    max_ticks = 20 if a.fast else zipdpl.pick(None, 20)
    t0 = time.time()
    try:
        res = demo(
            a.checkpoint, a.out, a.seed, max_ticks, html=not a.no_html, warmup_ticks=a.warmup
        )
    except ValueError as e:
        print(f"zipdpl demo: {e}", file=sys.stderr)
        return 2
    ok = sum(s["success"] for s in res["trials"].values())
    print(f"\n{ok}/3 bag states unzipped in {time.time() - t0:.0f} s. Files:")
    for f in res["files"]:
        print(f"  {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
