"""Experiments: train a model variant and evaluate it in one call, and the paper's ablation A-E.

Paper, Sec. IV-B and Tables I-II: five models (A-E) trained on the same demonstrations and each
tried 30 times per initial bag state; Table I gives the success rates, Table II the fingertip
loads of B (without tactility) and D (with it) in states (i) and (iii). Here a *variant* is a
``ModelConfig``: one of A-E or any change of it, e.g. ``ModelConfig(num_points=8)``.

    from zipdpl.experiment import experiment
    row = experiment(ModelConfig(num_points=8))   # the class setting: a few minutes on a laptop
    row = experiment("B", epochs=300, trials=30)   # the paper's protocol, as `reproduce` runs it

``experiment`` trains (resuming a run folder it finds unfinished, skipping one that is finished),
evaluates with ``zipdpl.evaluate`` (reusing an evaluation of the same checkpoint and protocol) and
returns one row of Table I/II. ``python -m zipdpl reproduce`` runs A-E over several training
seeds and writes the tables (``zipdpl.reproduce``).
"""

import json
from dataclasses import dataclass
from pathlib import Path

import zipdpl
from zipdpl.atomic import write_text
from zipdpl.model import VARIANTS, ModelConfig, get_variant
from zipdpl.sim.env import SCENE_VERSION
from zipdpl.train import DEFAULT_EPOCHS, TrainConfig

DEFAULT_WINDOW, DEFAULT_LR = TrainConfig.window, TrainConfig.lr

# The paper's Table I (success rate, %) and Table II (fingertip load, N), as printed.
PAPER_SUCCESS = {
    "A": {"i": 23.3, "ii": 0.0, "iii": 26.7, "all": 16.7},
    "B": {"i": 83.3, "ii": 0.0, "iii": 86.7, "all": 56.7},
    "C": {"i": 63.3, "ii": 23.3, "iii": 36.7, "all": 41.1},
    "D": {"i": 96.7, "ii": 86.7, "iii": 96.7, "all": 93.3},
    "E": {"i": 63.3, "ii": 63.3, "iii": 56.7, "all": 61.1},
}
PAPER_LOAD = {  # {model: {state: (max, avg)}}
    "B": {"i": (15.8, 8.0), "iii": (22.5, 10.1)},
    "D": {"i": (12.5, 7.8), "iii": (14.7, 8.0)},
}


@dataclass(frozen=True)
class Setting:
    """How long to train and how many trials to run: one row of ``SETTINGS``."""

    epochs: int
    """Training epochs."""
    window: int | None
    """Training window in ticks (``TrainConfig.window``; None: whole sequences)."""
    lr: float
    """Adam's learning rate."""
    trials: int
    """Evaluation trials per bag state (the paper: 30)."""
    max_ticks: int | None = None
    """Cut trials at this many ticks (None: the full 10 s)."""


SETTINGS = {
    # what `reproduce` runs: the shipped model D's training, the default of `python -m zipdpl
    # train` (docs/training.md), and the paper's protocol of 30 trials per state
    "paper": Setting(epochs=DEFAULT_EPOCHS, window=DEFAULT_WINDOW, lr=DEFAULT_LR, trials=30),
    # for a class: the recipe cut to 40 epochs (about 5 minutes of training on a 2-core laptop),
    # 10 trials per state; a shorter run than the recipe's, so a weaker controller (notebook 08)
    "class": Setting(epochs=40, window=DEFAULT_WINDOW, lr=DEFAULT_LR, trials=10),
    # for tests and ZIPDPL_FAST: seconds; the numbers mean nothing
    "fast": Setting(epochs=1, window=50, lr=1e-2, trials=1, max_ticks=20),
}


def resolve(cfg) -> tuple[str, dict]:
    """A variant given as "A".."E" or a ``ModelConfig`` -> (nearest named variant, overrides).

    The nearest variant is the one with the fewest differing fields (ties go to D, then A-E), so
    ``ModelConfig(num_points=8)`` is D with ``{"num_points": 8}``.
    """
    if isinstance(cfg, str):
        get_variant(cfg)  # checks the name
        return cfg, {}
    if not isinstance(cfg, ModelConfig):
        raise ValueError(f"cfg: expected a variant name 'A'..'E' or a ModelConfig, got {cfg!r}")
    best = None
    for name in ["D", *sorted(set(VARIANTS) - {"D"})]:
        diff = cfg.differences(VARIANTS[name])
        if best is None or len(diff) < len(best[1]):
            best = (name, diff)
    return best


def variant_name(cfg) -> str:
    """ "D", or "D+num_points=8" for a changed variant."""
    variant, overrides = resolve(cfg)
    return variant + "".join(f"+{k}={v}" for k, v in sorted(overrides.items()))


ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DEMOS = ROOT / "data" / "sample" / "demos"
COLLECTED_DEMOS = "data/demos"  # where ``python -m zipdpl collect --n 36`` is told to write


def default_demos(data=None) -> str:
    """``data`` if given; else ``data/demos`` if it holds demos; else the committed sample demos,
    with one line saying so and how to collect the paper's 36."""
    if data is not None:
        return str(data)
    from zipdpl.data import demo_files

    if demo_files(COLLECTED_DEMOS)[0]:
        return COLLECTED_DEMOS
    n = len(demo_files(SAMPLE_DEMOS)[0])
    print(
        f"experiment: no demos in {COLLECTED_DEMOS}/, so training on the {n} sample demos in "
        f"data/sample/demos (the paper's 36: python -m zipdpl collect --n 36 --out "
        f"{COLLECTED_DEMOS} --seed 0)"
    )
    return str(SAMPLE_DEMOS)


def run_name(name: str, setting: str, seed: int, data: str, changes: dict) -> str:
    """The run folder's name: the variant, the setting, what was changed on top of the setting
    and the demos if not ``data/demos``, the training seed; e.g. ``D+num_points=8_class_s0`` or
    ``B_paper+epochs=450_s1``. Runs of other settings never share a folder."""
    extra = "".join(f"+{k}={v}" for k, v in sorted(changes.items()))
    if str(data) != COLLECTED_DEMOS:
        p = Path(data).resolve()
        label = "sample" if p == SAMPLE_DEMOS else "-".join(p.parts[-2:])
        extra += f"+data={label}"
    return f"{name}_{setting}{extra}_s{seed}"


def experiment(
    cfg="D",
    *,
    setting: str | None = None,
    epochs: int | None = None,
    trials: int | None = None,
    window="setting",
    seed: int = 0,
    eval_seed: int | None = None,
    data: str | None = None,
    out: str | None = None,
    workers: int = 1,
    progress_bar: bool = True,
    **train_fields,
) -> dict:
    """Train variant ``cfg`` and evaluate it; returns one row for Tables I and II.

    ``setting``: "class" (the default; ``SETTINGS``), "paper" or "fast" (the default under
    ZIPDPL_FAST); ``epochs``, ``trials`` and ``window`` override it. ``seed`` seeds the training;
    ``eval_seed`` the trials (default ``zipdpl.evaluate.DEFAULT_SEED``). ``data``: a folder of
    demos (default ``data/demos``, or the committed sample demos where none were collected). The
    run goes to ``out`` (default ``out/experiments/<run_name>``, a name that holds the variant,
    the setting and every change to it): ``checkpoint.pt``, ``log.jsonl`` and ``eval.json``;
    calling again with the same arguments reuses them. ``train_fields`` are other
    ``TrainConfig`` fields (e.g. ``lr=3e-3``).

    The row: ``name``, ``variant``, ``overrides``, ``seed``, ``epochs``, ``trials_per_state``,
    ``success`` {state: rate in [0, 1], "all": ...}, ``successes`` {state: count}, ``load``
    {state: (max, avg) or None}, ``mean_progress`` and ``dropped`` (over all trials),
    ``progress`` {state: mean progress} and ``drops`` {state: count}, ``train_s``, ``eval_s``,
    ``run``.
    """
    from zipdpl.checkpoint import RUN_CHECKPOINT, load_checkpoint
    from zipdpl.evaluate import DEFAULT_SEED, evaluate
    from zipdpl.policy import WARMUP_TICKS
    from zipdpl.train import read_log, train

    setting = setting or zipdpl.pick("class", "fast")
    if setting not in SETTINGS:
        raise ValueError(f"setting: expected one of {sorted(SETTINGS)}, got {setting!r}")
    s = SETTINGS[setting]
    changes = dict(train_fields)  # what differs from the setting, for the run folder's name
    if epochs is not None and epochs != s.epochs:
        changes["epochs"] = epochs
    if window != "setting" and window != s.window:
        changes["window"] = window
    if changes.get("lr") == s.lr:
        del changes["lr"]
    data = default_demos(data)
    epochs = s.epochs if epochs is None else epochs
    trials = s.trials if trials is None else trials
    window = s.window if window == "setting" else window
    train_fields.setdefault("lr", s.lr)
    eval_seed = DEFAULT_SEED if eval_seed is None else eval_seed
    variant, overrides = resolve(cfg)
    name = variant_name(cfg)
    run = Path(out or Path("out/experiments") / run_name(name, setting, seed, data, changes))
    tc = TrainConfig(
        variant=variant,
        overrides=overrides,
        data=str(data),
        out=str(run),
        epochs=epochs,
        seed=seed,
        val_demos=0,
        window=window,
        **train_fields,
    )
    # a run left in ``run`` goes on (or is reused when it is done); a new one starts quietly
    _, ckpt_path = train(tc, resume=(run / RUN_CHECKPOINT).exists(), progress_bar=progress_bar)
    log = read_log(run / "log.jsonl")
    train_s = log[-1]["time"] if log else None

    eval_path = run / "eval.json"
    want = {
        "epoch": load_checkpoint(ckpt_path)["epoch"],
        "trials_per_state": trials,
        "seeds": [eval_seed, eval_seed + trials - 1],
        "max_ticks": s.max_ticks,
        "warmup_ticks": WARMUP_TICKS,
        "scene_version": SCENE_VERSION,  # an evaluation on another simulator is not reused
    }
    res = None
    if eval_path.exists():
        res = json.loads(eval_path.read_text())
        if any(res.get(k) != v for k, v in want.items()):
            res = None  # another checkpoint or protocol: evaluate again
    if res is None:
        res = evaluate(
            run / RUN_CHECKPOINT,
            trials=trials,
            seed=eval_seed,
            workers=workers,
            max_ticks=s.max_ticks,
            progress_bar=progress_bar,
        )
        write_text(eval_path, json.dumps(res, indent=1))
    return row_from_results(res, name=name, seed=seed, train_s=train_s, run=str(run))


def row_from_results(res: dict, name: str, seed: int, train_s=None, run=None) -> dict:
    """One table row from ``zipdpl.evaluate``'s results."""
    variant, _, rest = name.partition("+")
    st = res["states"]
    return {
        "name": name,
        "variant": variant,
        "overrides": rest,
        "seed": seed,
        "epochs": res["epoch"],
        "trials_per_state": res["trials_per_state"],
        "success": {
            **{k: b["success_rate"] for k, b in st.items()},
            "all": res["overall"]["success_rate"],
        },
        "successes": {
            **{k: b["successes"] for k, b in st.items()},
            "all": res["overall"]["successes"],
        },
        "load": {
            k: None if b["load_max"] is None else (b["load_max"], b["load_mean"])
            for k, b in st.items()
        },
        "mean_progress": res["overall"]["mean_progress"],
        "dropped": res["overall"]["dropped"],
        "progress": {k: b["mean_progress"] for k, b in st.items()},  # mean per state
        "drops": {k: b["dropped"] for k, b in st.items()},  # trials that dropped the puller
        "outcomes": {k: b["outcomes"] for k, b in st.items()},  # how the trials ended, per state
        "scene_version": res.get("scene_version"),  # the simulator the trials ran on
        "train_s": train_s,
        "eval_s": res.get("wall_s"),
        "run": run,
    }
