"""Training on demonstrations: next-step prediction with the combined loss and annealed alpha.

Paper, Sec. IV-C ("Training"): 36 taught sequences of 10 s at 20 Hz, scaled to [0, 1]; 10,000
epochs; batch 18; Adam. The predictions for t+1 are compared with the data at t+1
(``zipdpl.losses.combined_loss``: g = g_i + g_p + g_a + alpha g_f, alpha raised per epoch by
``AlphaSchedule``).

    python -m zipdpl train --variant D --data data/demos --seed 0 --out out/train/D   # the recipe
    python -m zipdpl train ... --resume              # continue an interrupted run exactly
    python -m zipdpl train ... --overwrite           # replace the run in --out
    python -m zipdpl train ... --full                # the paper's setting (10,000 epochs; a GPU)
    python -m zipdpl train ... --set num_points=8    # any ModelConfig field

The defaults are this project's recipe, each departure from the paper a setting (docs/training.md
measures them): the joints predicted as a step from the present ones (``joint_output="step"``),
the expert's commands as labels (``labels="commands"``), 150 epochs of 100-tick windows drawn
within each demo's motion, the last ending where the motion ends (``window_to_end``), lr 3e-3. It
trains model D on the 36 demos in about 15 minutes at one thread on this project's 2-core CPU;
docs/results.md has what the shipped D it made opens. ``--full`` sets the paper's: 10,000 epochs
of whole sequences at lr 1e-3, the alpha ramp over the first 1,000, the printed g_a, the next
joints as labels, the angle output.

The run folder holds ``checkpoint.pt`` (the latest, every ``--checkpoint-every`` epochs; what
``--resume`` and the policy load), ``log.jsonl`` (one line per epoch: every loss term, alpha, the
validation terms, and on validation epochs the held-out demos' teacher-forced next-step error of
the arm joints in mrad against their labels, ``val_next_step_mrad``, beside copying the present
joints, ``val_copy_mrad``) and ``loss.png``. The command refuses to start a fresh run in a folder
that holds a checkpoint or a log: ``--resume`` continues it, ``--overwrite`` replaces it. A run
resumed before its first checkpoint starts from epoch 0, and says so.

From Python: ``train(TrainConfig(variant="D", data="data/demos", out="out/train/D"))``.

Plumbing worth knowing: every random draw (initial weights, batch order, input noise) comes from
``seed``; checkpoints hold the random generators' states too, so a resumed run ends with the same
weights, bit for bit, as one that never stopped (tests/test_train.py checks it). Checkpoints are
plain tensors and Python values, loaded with ``torch.load(weights_only=True)``.
"""

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import zipdpl
from zipdpl.atomic import write_text
from zipdpl.checkpoint import (
    RUN_CHECKPOINT,
    config_from_dict,
    config_to_dict,
    load_checkpoint,
    release_checkpoint,
    save_checkpoint,
)
from zipdpl.checks import check_int, check_number
from zipdpl.data import LABELS, DemoDataset, add_noise, find_demos, split_demos
from zipdpl.fastmode import say
from zipdpl.losses import AlphaSchedule, combined_loss
from zipdpl.model import (
    RECIPE_JOINT_OUTPUT,
    DeepPredictiveModel,
    ModelConfig,
    get_variant,
    model_name,
)
from zipdpl.perf import flush_denormals, keep_freed_memory

LOG = "log.jsonl"
PAPER_EPOCHS = 10_000
DEFAULT_EPOCHS = 150


@dataclass
class TrainConfig:
    """One training run. Defaults: the paper's setup, with epochs chosen for a 2-core CPU."""

    variant: str = "D"
    """Model of the paper's Evaluation, "A" .. "E" (``zipdpl.model.VARIANTS``)."""
    overrides: dict = field(default_factory=dict)
    """ModelConfig fields to change on top of the variant, e.g. ``{"num_points": 8}``."""
    data: str = "data/demos"
    """Folder of demo .npz files (``python -m zipdpl collect``)."""
    out: str = "out/train/D"
    """Run folder: checkpoint.pt, log.jsonl, loss.png."""
    epochs: int = DEFAULT_EPOCHS
    """Passes over the training set (the paper: 10,000; ``full=True``)."""
    batch_size: int = 18
    """Sequences per batch (the paper: 18)."""
    lr: float = 3e-3
    """Adam's learning rate (the paper's setup: Adam's default 1e-3; the recipe's windows give
    twice the updates, of smaller batches of time, and take 3e-3: docs/training.md)."""
    lr_schedule: str = "constant"
    """"constant": ``lr`` throughout (the paper's Adam); "cosine": ``lr`` x (1 + cos(pi x epoch /
    epochs)) / 2, set at the start of each epoch (epochs, not batches, are counted), falling from
    ``lr`` to near 0 at the last epoch (Loshchilov and Hutter, SGDR, 2017), so the final weights
    are not the last of a noisy walk. ``--resume`` with other ``epochs`` stretches the curve from
    where it is."""
    betas: tuple = (0.9, 0.999)
    """Adam's betas."""
    seed: int = 0
    """Seeds the weights, the batch order, the input noise and the validation split."""
    val_demos: int = 3
    """Demos held out for validation, one per bag state in turn (0: train on all)."""
    image_noise: float = 0.02
    """Std of Gaussian noise added to input images, in [0, 1] units (targets stay clean)."""
    joints_noise: float = 0.005
    """Std of Gaussian noise added to input joints, in [0, 1] units (the demos span 0.1..0.9):
    about one tick's motion. 0.05 did no better or worse at 100 epochs (docs/training.md)."""
    joint_loss: str = "per_joint"
    """How g_a (SMT variants) is averaged: "per_joint", over the M joints (the usual cross-entropy,
    J = 1000 times Eq. AngleLoss), or "paper", over M x J as Eq. AngleLoss prints it. With "paper",
    g_a is so small beside g_i that the LSTM learns the joints only once the image loss has
    settled: after 12 epochs (24 updates) model D still predicts every joint's mean, 0.1-0.35 rad
    off, where "per_joint" has started to follow them (docs/results.md). The paper's 10,000 epochs
    leave time for that; a CPU run of a few hundred does not. ``--full`` uses "paper"."""
    window: int | None = 100
    """Train on windows of this many ticks instead of whole sequences (None: whole sequences, as
    the paper; the recipe: 100). Each epoch cuts T // window windows from every demo, the first at
    tick 0 (where a trial starts), the last ending where the motion ends (``window_to_end``), the
    others at random ticks of the demo's motion (not in the frames it holds after an early
    success, which teach only to stand still: docs/training.md), and shuffles them; each window
    starts from a zero LSTM state (``burn_in``: from the trial's). The same compute then makes
    T // window times more updates, from batches mixed over demos and times."""
    window_to_end: bool = True
    """With ``window`` (and two or more windows per demo): the last of each demo's windows ends at
    the last tick of its motion, the first starts at tick 0, those between at random (the recipe;
    False: all but the first at random). Drawn at random, a window covers a tick near the end of
    the motion in few epochs: the last tick of a (ii) demo whose motion lasts 173 ticks falls in
    a random 100-tick window in 1 of 74 epochs, so the end of the pull, where a slow arm runs out
    of time, was the least trained (docs/research-log.md)."""
    burn_in: bool = False
    """With ``window``: start each window's LSTM from the state it has in a trial at that tick,
    the model run without gradient over the demo's ticks before the window (from tick 0, with the
    same input noise), instead of from a zero state. In a trial the LSTM runs the whole 10 s from
    tick 0; windows from a zero state never show it a state older than ``window`` ticks. Not in
    the paper (it trains whole sequences); "burn-in" as in recurrent replay (Kapturowski et al.,
    R2D2, 2019). docs/research-log.md measures it."""
    labels: str = "commands"
    """What the joint predictions learn: "commands", the arm targets the expert sent at t (the
    robot is driven by commands, and its servos move a little less per tick than commanded), or
    "next_joints", the joints measured at t + 1 (the paper). ``zipdpl.data.demo_labels``."""
    joint_output: str = RECIPE_JOINT_OUTPUT
    """``ModelConfig.joint_output`` for every variant: "step", the step from the present joints
    (this project's recipe), or "angle", the joints at t+1 themselves (the paper). An entry in
    ``overrides`` wins. docs/training.md gives both measured."""
    feedback: float = 0.0
    """Share of the model's own joint prediction in its joint input during training, from the
    second tick on: joints_in_t = (1 - feedback) joints_t + feedback x prediction_t. 0: teacher
    forcing, as the paper. Not in the paper, measured and not adopted: a study,
    zipdpl/research/feedback.py (docs/research-log.md)."""
    alpha_start: float = 1e-4
    """alpha at epoch 0 (the paper: 1e-4)."""
    alpha_end: float = 0.1
    """alpha from ``alpha_end_epoch`` on (the paper: 0.1)."""
    alpha_end_epoch: int | None = None
    """Epoch from which alpha = alpha_end; None: a tenth of the epochs (paper: 1000 of 10,000)."""
    checkpoint_every: int = 10
    """Write checkpoint.pt every this many epochs (and at the end)."""
    val_every: int = 10
    """Compute the validation loss every this many epochs."""
    device: str = "auto"
    """"auto" (CUDA when present, else CPU), "cpu" or "cuda"."""
    threads: int | None = None
    """CPU threads for torch (None: torch's default, all cores)."""

    def model_config(self) -> ModelConfig:
        return get_variant(self.variant, **{"joint_output": self.joint_output, **self.overrides})

    def name(self) -> str:
        """The model trained: "D", or "D+num_points=8" for a changed variant."""
        return model_name(self.variant, self.model_config())

    def joints_weight(self) -> float:
        """The weight of g_a in g (see ``joint_loss``); 1 without SMT (MSE of the joints)."""
        cfg = self.model_config()
        return float(cfg.bins) if (self.joint_loss == "per_joint" and cfg.use_smt) else 1.0

    def lr_at(self, epoch: int) -> float:
        """Adam's learning rate in ``epoch`` (``lr_schedule``)."""
        if self.lr_schedule == "cosine":
            return self.lr * 0.5 * (1.0 + math.cos(math.pi * epoch / self.epochs))
        return self.lr

    def schedule(self) -> AlphaSchedule:
        end = self.alpha_end_epoch or max(1, self.epochs // 10)
        return AlphaSchedule(self.alpha_start, self.alpha_end, end)


LR_SCHEDULES = ("constant", "cosine")
ABSENT_MEANS = {"window_to_end": False, "burn_in": False, "lr_schedule": "constant"}
"""Settings added after runs were saved, and what a run whose checkpoint lacks them did (for
``resume``: such a run is not taken for one of today's recipe)."""


class TrainingDiverged(RuntimeError):
    """A loss term became NaN or inf; the last good checkpoint is kept."""


# ---- the training loop -------------------------------------------------------------------------


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"device: expected 'auto', 'cpu' or 'cuda', got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' asked for, but torch sees no CUDA device")
    return torch.device(name)


def _check_config(tc: TrainConfig):
    for name in ("epochs", "batch_size", "checkpoint_every", "val_every"):
        check_int(name, getattr(tc, name))
    for name in ("image_noise", "joints_noise"):
        check_number(name, getattr(tc, name), 0, 1)
    if tc.labels not in LABELS:
        raise ValueError(f"labels: expected one of {LABELS}, got {tc.labels!r}")
    if tc.joint_loss not in ("per_joint", "paper"):
        raise ValueError(f"joint_loss: expected 'per_joint' or 'paper', got {tc.joint_loss!r}")
    check_int("window", tc.window, 2, none=True, what="ticks")
    if tc.burn_in and (tc.window is None or tc.feedback):
        raise ValueError(
            "burn_in: needs windows (window = None trains whole sequences from tick 0) and "
            f"teacher forcing (feedback = 0); got window={tc.window}, feedback={tc.feedback}"
        )
    check_number("feedback", tc.feedback, 0, 1, hi_open=False)
    check_number("lr", tc.lr, 0, 1, lo_open=True)
    if tc.lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule: expected one of {LR_SCHEDULES}, got {tc.lr_schedule!r}")


def _step(lt, opt, epoch, ckpt_path, bar):
    """One Adam step on the loss ``lt``, or ``TrainingDiverged`` if a term is NaN or inf."""
    terms = lt.as_dict()
    bad = [k for k, v in terms.items() if not np.isfinite(v)]
    if bad:
        bar.close()
        good = load_checkpoint(ckpt_path)["epoch"] if ckpt_path.exists() else None
        raise TrainingDiverged(
            f"loss term {bad[0]!r} became {terms[bad[0]]} at epoch {epoch}; "
            + (
                f"the last good checkpoint {ckpt_path} (epoch {good}) is kept"
                if good is not None
                else "no checkpoint had been written yet"
            )
            + ". Try a smaller --lr."
        )
    opt.zero_grad(set_to_none=True)
    lt.total.backward()
    opt.step()


def window_starts(dataset: DemoDataset, window: int, gen: torch.Generator, to_end=False):
    """One epoch's windows (``TrainConfig.window``), shuffled: (items, starts), each (N x T //
    window,). T // window windows per demo: the first at tick 0, the others at random starts
    within the demo's motion (``DemoDataset.motion_ticks``: a window ends at its last real frame
    at the latest, or at tick ``window`` where the motion is shorter than a window). ``to_end``
    (``TrainConfig.window_to_end``): the last ends at the motion's last tick (that latest start)."""
    per = dataset.length // window
    items = torch.arange(len(dataset)).repeat_interleave(per)
    room = torch.tensor([max(m, window) - window + 1 for m in dataset.motion_ticks])[items]
    starts = (torch.rand(items.shape, generator=gen) * room).long().clamp_(max=room - 1)
    if to_end and per >= 2:
        starts[per - 1 :: per] = room[per - 1 :: per] - 1
    starts[::per] = 0
    order = torch.randperm(len(items), generator=gen)
    return items[order], starts[order]


@torch.no_grad()
def burn_in_state(model, dataset: DemoDataset, idx, starts, noise, gen, device) -> tuple:
    """``TrainConfig.burn_in``: the LSTM state (h, c), each (1, B, hidden), at each window's
    start: the model run teacher-forced, without gradient, over ticks 0 .. start-1 of its demo
    (zero where the window starts at tick 0). ``noise``: (image, joints) std, as the window's."""
    hidden = model.cfg.hidden
    h = torch.zeros(1, len(idx), hidden, device=device)  # (1, B, hidden)
    c = torch.zeros_like(h)
    for j in torch.nonzero(starts > 0).flatten().tolist():
        s = int(starts[j])
        seq = dataset.batch(idx[j : j + 1])  # the whole demo, (1, T, ...)
        pre = {k: v[:, :s] for k, v in seq.items()}  # ticks 0 .. s-1
        pre = add_noise(pre, *noise, generator=gen)
        pre = {k: v.to(device) for k, v in pre.items()}
        tactile = pre["tactile"] if model.cfg.use_tactile else None
        out = model(pre["image"], tactile, pre["joints"])
        h[:, j], c[:, j] = out.state[0][:, 0], out.state[1][:, 0]
    return h, c


def batch_loss(
    model,
    inputs: dict,
    targets: dict,
    alpha: float,
    joints_weight: float = 1.0,
    feedback=0.0,
    state=None,
):
    """The combined loss g of one batch: the model run over ``inputs`` (image, tactile, joints,
    as ``DemoDataset.batch`` gives them; ``feedback`` as in ``TrainConfig``), its predictions
    compared with ``targets`` (the joint predictions with ``targets["joints_target"]`` where the
    demos carry their own labels, zipdpl/research/blend.py; else with the next joints).
    ``state``: the LSTM's initial (h, c) (``burn_in_state``; None: zeros)."""
    tactile = inputs["tactile"] if model.cfg.use_tactile else None
    if feedback:  # a study, measured and not adopted (zipdpl/research/feedback.py)
        from zipdpl.research.feedback import forward_with_feedback

        out = forward_with_feedback(model, inputs["image"], tactile, inputs["joints"], feedback)
    else:  # teacher forcing, as the paper
        out = model(inputs["image"], tactile, inputs["joints"], state)
    return combined_loss(
        out,
        targets["image"],
        targets["tactile"],
        targets.get("joints_target", targets["joints"]),
        alpha,
        smt=getattr(model, "smt", None),
        joints_weight=joints_weight,
    )


def train(tc: TrainConfig, resume: bool = False, progress_bar: bool = True, on_epoch=None):
    """Train a model on the demos in ``tc.data``; returns (model, path of the final checkpoint).

    ``resume``: continue from ``tc.out``/checkpoint.pt (same settings required). ``on_epoch``:
    optional ``f(epoch, model, row)`` called after each epoch with the log row (e.g. to record
    attention points for a plot). Raises ``TrainingDiverged`` if a loss term turns NaN or inf.
    """
    _check_config(tc)
    cfg = tc.model_config()
    schedule = tc.schedule()
    out = Path(tc.out)
    ckpt_path, log_path = out / RUN_CHECKPOINT, out / LOG
    device = pick_device(tc.device)
    if tc.threads is not None:
        torch.set_num_threads(tc.threads)
    keep_freed_memory()  # plumbing: reuse freed activations (zipdpl/perf.py)
    flush_denormals()  # plumbing: subnormal floats as zero, twice as fast late in a run (perf.py)

    files = find_demos(tc.data)
    train_files, val_files = split_demos(files, tc.val_demos, tc.seed)
    train_set = DemoDataset(train_files, labels=tc.labels)
    if tc.window is not None and tc.window > train_set.length:
        raise ValueError(
            f"window: {tc.window} ticks is longer than the demos ({train_set.length} ticks)"
        )
    val_set = DemoDataset(val_files, train_set.bounds, tc.labels) if val_files else None

    torch.manual_seed(tc.seed)  # the initial weights
    model = DeepPredictiveModel(cfg).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, betas=tuple(tc.betas))
    gen = torch.Generator().manual_seed(tc.seed + 1)  # batch order and input noise
    start = 0
    if resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if "optimizer" not in ckpt:
            raise ValueError(
                f"{ckpt_path}: a released checkpoint (no optimizer state) cannot resume"
            )
        if ckpt["config"] != config_to_dict(cfg) or ckpt["variant"] != tc.variant:
            raise ValueError(
                f"{ckpt_path}: the run there is variant {ckpt['variant']} with "
                f"{config_from_dict(ckpt['config']).differences()}; you asked for variant "
                f"{tc.variant} with {cfg.differences()}: use another --out or the same settings"
            )
        saved = ckpt.get("train_config", {})
        now = _jsonable(dataclasses.asdict(tc))
        # A setting added after the run was saved counts as what that run did: its default then
        saved = {**_jsonable(dataclasses.asdict(TrainConfig())), **ABSENT_MEANS, **saved}
        changed = {
            k: (saved.get(k), now[k])
            for k in now
            if k not in ("epochs", "device", "threads", "out") and saved.get(k) != now[k]
        }
        if changed:
            raise ValueError(
                f"{ckpt_path}: cannot resume with changed settings {changed} (saved, asked)"
            )
        if ckpt.get("scene_version") != train_set.scene_version:
            raise ValueError(
                f"{ckpt_path}: the run there trained on demos of scene version "
                f"{ckpt.get('scene_version')!r}, {tc.data} holds scene version "
                f"{train_set.scene_version!r}: use another --out, or --overwrite to start again"
            )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        gen.set_state(ckpt["rng"])
        torch.set_rng_state(ckpt["torch_rng"])
        start = ckpt["epoch"]
        _truncate_log(log_path, start)
    else:  # a fresh run: no rows of an earlier one (e.g. killed before its first checkpoint)
        if resume:
            killed = " (a run killed before it wrote one: its log is dropped)"
            print(
                f"resume: no checkpoint {ckpt_path}, so training starts from epoch 0"
                + (killed if log_path.exists() else ""),
                flush=True,
            )
        log_path.unlink(missing_ok=True)
    done = read_log(log_path) if start else []
    elapsed = done[-1]["time"] if done else 0.0  # the log's time counts every part of a run
    if start >= tc.epochs:
        return model.eval(), ckpt_path

    payload_static = {
        "format": "zipdpl-checkpoint",
        "version": zipdpl.__version__,
        "variant": tc.variant,
        "config": config_to_dict(cfg),
        "bounds": train_set.bounds.to_dict(),
        "command_offset": train_set.command_offset.clone(),
        "train_config": _jsonable(dataclasses.asdict(tc)),
        "train_files": [f.name for f in train_files],
        "val_files": [f.name for f in val_files],
        "demo_seeds": list(train_set.seeds) + (list(val_set.seeds) if val_set else []),
        "scene_version": train_set.scene_version,
    }

    def checkpoint(epoch, alpha):
        save_checkpoint(
            ckpt_path,
            {
                **payload_static,
                "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                "optimizer": opt.state_dict(),
                "epoch": epoch,
                "alpha": alpha,
                "rng": gen.get_state(),
                "torch_rng": torch.get_rng_state(),
            },
        )

    n = len(train_set)
    joints_weight = tc.joints_weight()
    bar = tqdm(
        range(start, tc.epochs),
        initial=start,
        total=tc.epochs,
        desc=f"train {tc.name()}",
        disable=not progress_bar,
    )
    t0 = time.time()
    for epoch in bar:
        alpha = schedule(epoch)
        lr = tc.lr_at(epoch)
        for group in opt.param_groups:
            group["lr"] = lr
        model.train()
        sums: dict[str, float] = {}
        if tc.window is None:  # the paper: batches of whole sequences
            items, starts = torch.randperm(n, generator=gen), None
        else:
            items, starts = window_starts(train_set, tc.window, gen, tc.window_to_end)
        m = len(items)
        for i in range(0, m, tc.batch_size):
            idx = items[i : i + tc.batch_size]
            if starts is None:
                clean = train_set.batch(idx)
            else:
                clean = train_set.batch(idx, starts[i : i + tc.batch_size], tc.window)
            noisy = add_noise(clean, tc.image_noise, tc.joints_noise, generator=gen)
            clean = {k: v.to(device) for k, v in clean.items()}
            noisy = {k: v.to(device) for k, v in noisy.items()}
            state = None
            if tc.burn_in:
                noise = (tc.image_noise, tc.joints_noise)
                state = burn_in_state(
                    model, train_set, idx, starts[i : i + tc.batch_size], noise, gen, device
                )
            lt = batch_loss(model, noisy, clean, alpha, joints_weight, tc.feedback, state)
            _step(lt, opt, epoch, ckpt_path, bar)
            for k, v in lt.as_dict().items():
                sums[k] = sums.get(k, 0.0) + v * len(idx)
        row = {"epoch": epoch, "alpha": alpha, "lr": lr, **{k: v / m for k, v in sums.items()}}
        if val_set is not None and ((epoch + 1) % tc.val_every == 0 or epoch + 1 == tc.epochs):
            row.update(
                {
                    f"val_{k}": v
                    for k, v in evaluate_loss(
                        model, val_set, alpha, joints_weight=joints_weight
                    ).items()
                }
            )
            # the fit in robot units on the held-out demos: the teacher-forced next-step error
            # of the 7 arm joints, beside copying the present joints (zipdpl/fit.py measures the
            # same against the expert's commands on fresh trials)
            err = next_step_joint_error(model, val_set)
            model.train()
            row["val_next_step_mrad"] = round(1000 * float(np.mean(err["model"][:7])), 4)
            row["val_copy_mrad"] = round(1000 * float(np.mean(err["copy"][:7])), 4)
        row["time"] = round(elapsed + time.time() - t0, 2)
        _append_log(log_path, row)
        bar.set_postfix({k: f"{row[k]:.4g}" for k in ("total", "image", "joints") if k in row})
        if on_epoch is not None:
            on_epoch(epoch, model, row)
        if (epoch + 1) % tc.checkpoint_every == 0 or epoch + 1 == tc.epochs:
            checkpoint(epoch + 1, alpha)
    bar.close()
    try:
        plot_log(log_path, out / "loss.png")
    except Exception as e:  # a plot must never lose a finished run
        print(f"could not plot the loss log: {e}", file=sys.stderr)
    return model.eval(), ckpt_path


@torch.no_grad()
def evaluate_loss(
    model, dataset: DemoDataset, alpha: float, batch_size: int = 18, joints_weight: float = 1.0
) -> dict:
    """Mean loss terms over ``dataset`` without noise (validation)."""
    model.eval()
    device = next(model.parameters()).device
    sums: dict[str, float] = {}
    for i in range(0, len(dataset), batch_size):
        idx = list(range(i, min(i + batch_size, len(dataset))))
        b = {k: v.to(device) for k, v in dataset.batch(idx).items()}
        lt = batch_loss(model, b, b, alpha, joints_weight)
        for k, v in lt.as_dict().items():
            sums[k] = sums.get(k, 0.0) + v * len(idx)
    model.train()
    return {k: v / len(dataset) for k, v in sums.items()}


@torch.no_grad()
def next_step_joint_error(model, dataset: DemoDataset) -> dict:
    """Teacher-forced next-step joint error in rad (m for the gripper): the mean over demos and
    ticks of |decoded prediction for t+1 - its label| per joint (the label: the joints at t+1,
    or the commands where the dataset's ``labels`` say so), and the same for "copying" the
    joints at t (the error of predicting no motion), the bar a useful model must beat."""
    model.eval()
    b = dataset.batch(range(len(dataset)))
    tac = b["tactile"] if model.cfg.use_tactile else None
    o = model(b["image"], tac, b["joints"])
    span = dataset.bounds.joints_hi - dataset.bounds.joints_lo  # [0, 1] -> rad, m
    target = b.get("joints_target", b["joints"])[:, 1:] * span
    pred = (o.joints[:, :-1] * span - target).abs().mean(dim=(0, 1))  # (8,)
    copy = (b["joints"][:, :-1] * span - target).abs().mean(dim=(0, 1))
    return {"model": pred.tolist(), "copy": copy.tolist()}


# ---- the loss log and its plot (plumbing) ------------------------------------------------------


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, default=list))


def _append_log(path: Path, row: dict):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def read_log(path) -> list[dict]:
    """The rows of a log.jsonl (a torn last line from a killed run is skipped)."""
    rows = []
    for line in Path(path).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def _truncate_log(path: Path, epoch: int):
    """Keep the log rows of epochs before ``epoch`` (those the checkpoint covers)."""
    if not path.exists():
        return
    rows = [r for r in read_log(path) if r["epoch"] < epoch]
    write_text(path, "".join(json.dumps(r) + "\n" for r in rows))


TERM_LABELS = {
    "total": "g (total)",
    "image": "g_i image",
    "tactile": "g_p tactility",
    "joints": "g_a joints",
    "points": "g_f attention points",
}


def plot_log(log_path, png_path=None, ax=None):
    """Plot every loss term (train solid, validation dashed) and alpha over epochs, on ``ax`` or a
    new figure; saved to ``png_path`` if given (without touching pyplot's backend)."""
    rows = read_log(log_path)
    if not rows:
        raise ValueError(f"{log_path}: empty loss log")
    if ax is None:
        if png_path is not None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(7, 4))
            ax = fig.subplots()
        else:
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(7, 4))
    else:
        fig = ax.figure
    ep = np.array([r["epoch"] for r in rows])
    for i, (k, label) in enumerate(TERM_LABELS.items()):
        if k not in rows[0]:
            continue
        ax.semilogy(ep, [r[k] for r in rows], color=f"C{i}", label=label)
        val = [(r["epoch"], r[f"val_{k}"]) for r in rows if f"val_{k}" in r]
        if val:
            ax.semilogy(*zip(*val, strict=True), "--", color=f"C{i}", alpha=0.7)
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (dashed: validation)")
    ax2 = ax.twinx()
    ax2.semilogy(ep, [r["alpha"] for r in rows], ":", color="k", label="alpha")
    ax2.set_ylabel("alpha (dotted)")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    if png_path is not None:
        fig.savefig(png_path, dpi=110)
    return ax


# ---- the command line --------------------------------------------------------------------------


def _parse_value(s: str):
    for conv in (int, float):
        try:
            return conv(s)
        except ValueError:
            pass
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    if "," in s:
        return tuple(_parse_value(x) for x in s.split(","))
    return s


FULL = {
    "epochs": PAPER_EPOCHS,
    "alpha_end_epoch": 1000,
    "joint_loss": "paper",
    "lr": 1e-3,
    "window": None,
    "burn_in": False,
    "window_to_end": False,
    "lr_schedule": "constant",
    "labels": "next_joints",
    "joint_output": "angle",
}
"""What ``--full`` sets: the paper's setting. 10,000 epochs of whole sequences at Adam's lr 1e-3,
alpha's ramp over the first 1,000, g_a as printed, the next joints as labels and the joints at
t+1 as the model's output. A flag typed beside it wins."""
FAST_EPOCHS = 2  # epochs in the fast mode (ZIPDPL_FAST=1) unless --epochs is typed


def parser() -> argparse.ArgumentParser:
    """The ``train`` command's flags: one per ``TrainConfig`` field (zipdpl/cli.py), plus --full,
    --set, --resume and --release."""
    from zipdpl.cli import add_config_flags

    p = argparse.ArgumentParser(prog="python -m zipdpl train", description=__doc__.split("\n")[0])
    add_config_flags(
        p,
        TrainConfig,
        skip={"overrides"},
        aliases={"val_demos": ["--val"]},
        shown={"out": "out/train/VARIANT"},
    )
    p.add_argument(
        "--full",
        action="store_true",
        help=f"the paper's setting: {PAPER_EPOCHS} epochs of whole sequences at lr 1e-3, alpha's "
        "ramp over the first 1000, --joint-loss paper, --labels next_joints, --joint-output "
        "angle (for a GPU); flags typed beside it win",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a ModelConfig field, e.g. --set num_points=8 (repeatable)",
    )
    run = p.add_mutually_exclusive_group()
    run.add_argument("--resume", action="store_true", help="continue the run in --out")
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="delete the run in --out (checkpoint, log, plot) and start afresh; without it, a "
        "fresh run into a folder that holds one is refused",
    )
    p.add_argument(
        "--release",
        default=None,
        metavar="PATH",
        help="also write the final checkpoint without optimizer state to PATH (for committing)",
    )
    return p


def config_from_args(argv) -> tuple[TrainConfig, argparse.Namespace]:
    """The ``TrainConfig`` that ``python -m zipdpl train ARGV`` runs, and the other flags."""
    from zipdpl.cli import config_flags_given

    p = parser()
    a = p.parse_args(argv)
    given = config_flags_given(a, TrainConfig)
    fields = {**(FULL if a.full else {}), **given}
    if "epochs" not in given and zipdpl.fast_mode():
        fields["epochs"] = min(fields.get("epochs", DEFAULT_EPOCHS), FAST_EPOCHS)
        say(f"{fields['epochs']} epochs", "--epochs")
    overrides = {}
    for item in a.set:
        if "=" not in item:
            p.error(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        overrides[k] = _parse_value(v)
    fields.setdefault("out", f"out/train/{fields.get('variant', TrainConfig.variant)}")
    tc = TrainConfig(overrides=overrides, **fields)
    try:
        tc.model_config()
        _check_config(tc)
    except (TypeError, ValueError) as e:
        p.error(str(e))
    return tc, a


RUN_FILES = (RUN_CHECKPOINT, LOG, "loss.png")  # what a run leaves in its folder


def check_fresh_run(out, overwrite: bool = False):
    """Refuse a fresh run into ``out`` where a run has left its checkpoint or log, unless
    ``overwrite``: then delete that run's files. (``python -m zipdpl train`` without --resume.)"""
    out = Path(out)
    found = [out / name for name in (RUN_CHECKPOINT, LOG) if (out / name).exists()]
    if not found:
        return
    if overwrite:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        print(f"--overwrite: deleted the run in {out}")
        return
    names = [f.name for f in found]
    if names[0] == RUN_CHECKPOINT:
        try:
            names[0] += f" of epoch {load_checkpoint(out / RUN_CHECKPOINT)['epoch']}"
        except ValueError:  # unreadable: named without its epoch
            pass
    what = ", ".join(names)
    raise ValueError(
        f"--out {out} holds a run ({what}): continue it with --resume, replace it with "
        "--overwrite, or choose another --out"
    )


def main(argv: list[str] | None = None) -> int:
    tc, a = config_from_args(argv)
    t = time.time()
    try:
        if not a.resume:
            check_fresh_run(tc.out, a.overwrite)
        _, path = train(tc, resume=a.resume)
    except TrainingDiverged as e:
        print(f"training stopped: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"zipdpl train: {e}", file=sys.stderr)
        return 2
    print(f"trained {tc.name()} for {tc.epochs} epochs in {time.time() - t:.0f} s; wrote {path}")
    if a.release:
        print(f"released {release_checkpoint(path, a.release)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
