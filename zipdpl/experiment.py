"""Experiments: train a model variant, evaluate it beside model D in one call, and the ablation A-E.

Paper, Sec. IV-B and Tables I-II: five models (A-E) trained on the same demonstrations and each
tried 30 times per initial bag state; Table I gives the success rates, Table II the fingertip
loads of B (without tactility) and D (with it) in states (i) and (iii). Here a *variant* is a
``ModelConfig``: one of A-E or any change of it, e.g. ``ModelConfig(num_points=4)``.

    from zipdpl.experiment import experiment, summary
    result = experiment(ModelConfig(num_points=4))  # the class setting, seeds 0 and 1, beside D
    print(summary(result))                          # bags opened per seed, and the verdict
    row = train_and_evaluate("B", setting="paper", seed=1)  # one run, as `reproduce` makes them

``train_and_evaluate`` trains one run (resuming a run folder it finds unfinished, skipping one
that is finished), evaluates it with ``zipdpl.evaluate`` (reusing an evaluation of the same
checkpoint and protocol) and returns one row of Table I/II. ``experiment`` does that for a
variant and for model D, over the same training seeds, and compares them with
``zipdpl.compare``: one short run's rate alone cannot say whether a change helped.
``python -m zipdpl reproduce`` runs A-E over several training seeds and writes the tables
(``zipdpl.reproduce``). ``RunJob`` and ``run_job`` make one ``train_and_evaluate`` a job that
runs on any back end of zipdpl/jobs.py (``reproduce --jobs``, ``--cluster``; ``python -m zipdpl
sweep``).
"""

import json
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import zipdpl
from zipdpl.atomic import write_text
from zipdpl.model import model_name, nearest_variant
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
    # for a class: the recipe cut to 40 epochs and 10 trials per state, minutes per run on a
    # 2-core laptop (the README has the measured time); a weaker controller than the recipe's
    "class": Setting(epochs=40, window=DEFAULT_WINDOW, lr=DEFAULT_LR, trials=10),
    # for tests and ZIPDPL_FAST: seconds; the numbers mean nothing
    "fast": Setting(epochs=1, window=50, lr=1e-2, trials=1, max_ticks=20),
}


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
    and the demos if not ``data/demos``, the training seed; e.g. ``D+num_points=4_class_s0`` or
    ``B_paper+epochs=450_s1``. Runs of other settings never share a folder."""
    extra = "".join(f"+{k}={v}" for k, v in sorted(changes.items()))
    if str(data) != COLLECTED_DEMOS:
        p = Path(data).resolve()
        label = "sample" if p == SAMPLE_DEMOS else "-".join(p.parts[-2:])
        extra += f"+data={label}"
    return f"{name}_{setting}{extra}_s{seed}"


RUNS = "out/experiments"  # where ``experiment`` keeps its run folders unless told otherwise
BASELINE = "D"  # the model a variant is placed beside: the paper's proposed model


def experiment(
    cfg="D",
    *,
    seeds=(0, 1),
    setting: str | None = None,
    epochs: int | None = None,
    trials: int | None = None,
    window="setting",
    eval_seed: int | None = None,
    data: str | None = None,
    runs=RUNS,
    workers: int = 1,
    progress_bar: bool = True,
    **train_fields,
) -> dict:
    """Train and evaluate model ``cfg`` for each training seed of ``seeds``, beside model D trained
    the same way on the same demos, and say whether the two differ beyond the seeds' spread.

    A rate from one short run says little on its own: the setting (epochs, demos) and the training
    seed move it as much as a change of the model does. So the variant's runs are compared with
    model D's in the same setting, on the same demos, for the same seeds, with
    ``zipdpl.compare.compare`` (the difference of the mean success rates over seeds, its 95 %
    interval from the seeds' spread and the trials, and the verdict). D's runs are the baseline
    of every variant: trained at the first call, reused by every later one (their run folders'
    names hold the setting, the demos and the seed). Where ``cfg`` is model D itself there is
    no baseline to train.

    ``seeds``: the training seeds, at least two for a verdict (one gives "spread unknown").
    ``runs``: the folder of the run folders (``out/experiments/<run_name>``, e.g.
    ``D+num_points=4_class+data=sample_s0`` and ``D_class+data=sample_s0``). The other arguments
    are ``train_and_evaluate``'s, the same for both models.

    Returns a dict: ``name`` (the variant's, ``zipdpl.model.model_name``), ``setting``,
    ``rows`` (the variant's rows, one per seed, as ``train_and_evaluate`` returns them),
    ``baseline`` (model D's rows, or None where ``cfg`` is D), ``comparison`` (a
    ``zipdpl.compare.Comparison`` of the variant against D, or None) and ``verdict`` (its
    verdict: "D > <name>", "<name> > D", "no difference beyond the spread", "spread unknown: ...",
    or, for D itself, that no baseline is needed). ``summary(result)`` puts it in a few lines.
    """
    from zipdpl.compare import compare

    seeds = list(seeds)
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds: expected distinct training seeds, got {seeds!r}")
    setting = setting or zipdpl.pick("class", "fast")
    data = default_demos(data)
    kw = dict(
        setting=setting,
        epochs=epochs,
        trials=trials,
        window=window,
        eval_seed=eval_seed,
        data=data,
        runs=runs,
        workers=workers,
        progress_bar=progress_bar,
        **train_fields,
    )
    name = model_name(cfg)
    rows = [train_and_evaluate(cfg, seed=s, **kw) for s in seeds]
    result = dict(name=name, setting=setting, rows=rows, baseline=None, comparison=None)
    if name == BASELINE:
        result["verdict"] = f"this is model {BASELINE} itself: no baseline needed"
        return result
    result["baseline"] = [train_and_evaluate(BASELINE, seed=s, **kw) for s in seeds]
    result["comparison"] = compare(rows, result["baseline"], name, BASELINE)
    result["verdict"] = result["comparison"].verdict
    return result


def summary(result: dict) -> str:
    """``experiment``'s result in a few lines: each model's bags opened per training seed, and the
    comparison with its verdict."""

    def counts(rs):
        n = 3 * rs[0]["trials_per_state"]
        per_seed = ", ".join(f"{r['successes']['all']}" for r in rs)
        return f"{per_seed} of {n} (seeds {', '.join(str(r['seed']) for r in rs)})"

    lines = [f"{result['name']} ({result['setting']} setting): {counts(result['rows'])}"]
    if result["baseline"] is not None:
        lines.append(f"{BASELINE} ({result['setting']} setting): {counts(result['baseline'])}")
        lines.append(str(result["comparison"]))
    else:
        lines.append(result["verdict"])
    return "\n".join(lines)


def train_and_evaluate(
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
    runs=RUNS,
    workers: int = 1,
    progress_bar: bool = True,
    **train_fields,
) -> dict:
    """Train model ``cfg`` with one training seed and evaluate it; returns one row for Tables I
    and II.

    ``setting``: "class" (the default; ``SETTINGS``), "paper" or "fast" (the default under
    ZIPDPL_FAST); ``epochs``, ``trials`` and ``window`` override it. ``seed`` seeds the training;
    ``eval_seed`` the trials (default ``zipdpl.evaluate.DEFAULT_SEED``). ``data``: a folder of
    demos (default ``data/demos``, or the committed sample demos where none were collected). The
    run goes to ``out`` (default ``<runs>/<run_name>``, a name that holds the variant, the
    setting and every change to it): ``checkpoint.pt``, ``log.jsonl`` and ``eval.json``;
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
    variant, overrides = nearest_variant(cfg)
    name = model_name(cfg)
    run = Path(out or Path(runs) / run_name(name, setting, seed, data, changes))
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


# ---- one run as a job (zipdpl/jobs.py): the same row on any back end -------------------------

LOCK_WAIT_S = 120.0
"""How long a job waits for its run folder while another process holds it (a worker of a driver
that was killed, finishing its last moments) before it fails."""


@dataclass(frozen=True)
class RunJob:
    """One ``train_and_evaluate`` as a job: what ``run_job`` needs, on any machine."""

    cfg: object
    """The model: "A".."E" or a ``ModelConfig``."""
    seed: int
    """The training seed."""
    cwd: str
    """The driver's working folder: relative paths (the demos, the run folder) are read from there
    on every machine, so it must exist there (a shared filesystem, or the repository cloned at the
    same path on each machine: docs/cluster.md)."""
    threads: int | None = None
    """torch threads of the training (None: torch's default, all cores). A training's numbers
    depend on it: the same seed gives the same row for the same count."""
    kw: dict = field(default_factory=dict)
    """The other arguments of ``train_and_evaluate`` (setting, data, out, trials, workers, ...)."""

    def label(self) -> str:
        """The job in messages: "model A, training seed 0"."""
        return f"model {model_name(self.cfg)}, training seed {self.seed}"


def run_job(job: RunJob, train=None) -> dict:
    """Run one job in a worker (or in this process): ``train_and_evaluate`` (or ``train``, a
    function of the same arguments) in the driver's folder with the job's torch threads, waiting
    up to ``LOCK_WAIT_S`` for a busy run folder; returns its row. This process's folder and
    threads are left as they were."""
    import torch

    from zipdpl.runlock import RunFolderBusy

    if not os.path.isdir(job.cwd):
        raise ValueError(
            f"{job.cwd}: the driver's folder is not on this machine ({socket.gethostname()}): "
            "the demos and the run folders need a shared filesystem, or the repository at the "
            "same path on every machine (docs/cluster.md)"
        )
    here, threads = os.getcwd(), torch.get_num_threads()
    os.chdir(job.cwd)
    try:
        if job.threads is not None:
            torch.set_num_threads(job.threads)
        deadline = time.time() + LOCK_WAIT_S
        while True:
            try:
                return (train or train_and_evaluate)(job.cfg, seed=job.seed, **job.kw)
            except RunFolderBusy:
                if time.time() > deadline:
                    raise
                time.sleep(1.0)
    finally:
        torch.set_num_threads(threads)
        os.chdir(here)
