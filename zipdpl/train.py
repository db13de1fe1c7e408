"""Training on demonstrations: next-step prediction with the combined loss and annealed alpha.

Paper, Sec. IV-C ("Training"): 36 taught sequences of 10 s at 20 Hz, scaled to [0, 1]; 10,000
epochs; batch 18; Adam. The predictions for t+1 are compared with the data at t+1
(``zipdpl.losses.combined_loss``: g = g_i + g_p + g_a + alpha g_f, alpha raised per epoch by
``AlphaSchedule``).

    python -m zipdpl train --variant D --data data/demos --seed 0 --out out/train/D   # the recipe
    python -m zipdpl train ... --full                # the paper's setting (10,000 epochs; a GPU)

(the command and its flags: zipdpl/train_cli.py). From Python:

    train(TrainConfig(variant="D", data="data/demos", out="out/train/D"))

The defaults are this project's recipe, each departure from the paper a setting whose reasons and
measurements are in docs/training.md: the joints predicted as a step from the present ones
(``ModelConfig.joint_output``), the expert's commands as labels (``labels``), 100-tick windows
drawn within each demo's motion, the last ending where the motion ends (``window_to_end``), lr
3e-3, 150 epochs.

``train`` is the loop and nothing else. Three plain hooks (``Hooks``) let a study change it without
a switch here: the forward function (how the model runs over a batch; default: teacher forcing, as
the paper), the window sampler (which windows an epoch trains on) and the learning-rate schedule.
The studies that use them (burn-in, feedback, a cosine schedule) live in zipdpl/research/.

The run folder holds ``checkpoint.pt`` (the latest, every ``checkpoint_every`` epochs; what a
resumed run and the policy load), ``log.jsonl`` (one line per epoch: every loss term, alpha, the
validation terms, and on validation epochs the held-out demos' teacher-forced next-step error of
the arm joints in mrad against their labels, ``val_next_step_mrad``, beside copying the present
joints, ``val_copy_mrad``) and ``loss.png``.

Plumbing worth knowing: every random draw (initial weights, batch order, input noise) comes from
``seed``; checkpoints hold the random generators' states too, so a resumed run ends with the same
weights, bit for bit, as one that never stopped (tests/test_train.py checks it). Checkpoints are
plain tensors and Python values, loaded with ``torch.load(weights_only=True)``.
"""

import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import zipdpl
from zipdpl.atomic import atomic_path, write_text
from zipdpl.checkpoint import (
    RUN_CHECKPOINT,
    averaged_epochs,
    check_resumable,
    config_to_dict,
    load_checkpoint,
    save_checkpoint,
)
from zipdpl.checks import check_int, check_number, check_positive_float
from zipdpl.data import LABELS, DemoDataset, add_noise, find_demos, split_demos
from zipdpl.losses import AlphaSchedule, LossWeights, combined_loss, weigh
from zipdpl.model import DeepPredictiveModel, ModelConfig, ModelOutput, get_variant, model_name
from zipdpl.perf import flush_denormals, keep_freed_memory
from zipdpl.predictions import log_fields, pool, prediction_errors
from zipdpl.runlock import run_lock

LOG = "log.jsonl"
PAPER_EPOCHS = 10_000
DEFAULT_EPOCHS = 150


@dataclass
class TrainConfig:
    """One training run. Defaults: this project's recipe (module docstring); ``--full`` in
    zipdpl/train_cli.py gives the paper's setting."""

    variant: str = "D"
    """Model of the paper's Evaluation, "A" .. "E" (``zipdpl.model.VARIANTS``)."""
    overrides: dict = field(default_factory=dict)
    """ModelConfig fields to change on top of the variant, e.g. ``{"num_points": 8}`` or the
    paper's joint output ``{"joint_output": "angle"}``."""
    data: str = "data/demos"
    """Folder of demo .npz files (``python -m zipdpl collect``)."""
    out: str = "out/train/D"
    """Run folder: checkpoint.pt, log.jsonl, loss.png."""
    epochs: int = DEFAULT_EPOCHS
    """Passes over the training set (the paper: 10,000)."""
    batch_size: int = 18
    """Sequences (or windows) per batch (the paper: 18)."""
    lr: float = 3e-3
    """Adam's learning rate (the paper: Adam's default 1e-3; the recipe's windows give more,
    shorter updates and take 3e-3: docs/training.md)."""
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
    about one tick's motion (docs/training.md)."""
    joint_loss: str = "per_joint"
    """How g_a (SMT variants) is averaged: "per_joint", over the M joints (the usual
    cross-entropy, J = 1000 times Eq. AngleLoss), or "paper", over M x J as Eq. AngleLoss prints
    it, which leaves g_a so small beside g_i that a short run learns the joints late
    (docs/training.md). ``--full`` uses "paper"."""
    window: int | None = 100
    """Train on windows of this many ticks instead of whole sequences (None: whole sequences, as
    the paper). Each epoch cuts T // window windows from every demo, the first at tick 0 (where a
    trial starts), the others within the demo's motion (not in the frames it holds after an early
    success), and shuffles them; each window starts from a zero LSTM state. The same compute then
    makes T // window times more updates, from batches mixed over demos and times."""
    window_to_end: bool = True
    """With ``window`` (and two or more windows per demo): the last of each demo's windows ends at
    the last tick of its motion, those between the first and the last at random (False: all but
    the first at random). At random, the end of a long pull falls in few windows, and that is where
    a slow arm runs out of time (docs/training.md)."""
    labels: str = "commands"
    """What the joint predictions learn: "commands", the arm targets the expert sent at t (the
    robot is driven by commands, and its servos move a little less per tick than commanded), or
    "next_joints", the joints measured at t + 1 (the paper). ``zipdpl.data.demo_labels``."""
    image_weight: float = 1.0
    """The weight of g_i in g (the paper: 1)."""
    tactile_weight: float = 1.0
    """The weight of g_p in g (the paper: 1)."""
    alpha_start: float = 1e-4
    """alpha at epoch 0 (the paper: 1e-4)."""
    alpha_end: float = 0.1
    """alpha from ``alpha_end_epoch`` on (the paper: 0.1)."""
    alpha_end_epoch: int | None = None
    """Epoch from which alpha = alpha_end; None: a tenth of the epochs (paper: 1000 of 10,000)."""
    average_epochs: int | None = None
    """Not in the paper: the model a run keeps (its checkpoint's ``model``, what the policy
    loads) is the mean of the weights at the end of each of the last ``average_epochs`` epochs;
    None (the recipe): the last fifth of the run (30 of the 150 epochs; ``averaged_epochs()``);
    0: the last epoch's weights, the paper. Averaging the late epochs' weights (Izmailov et al.
    2018, "Averaging weights leads to wider optima", SWA) smooths out the last updates' noise:
    with eight points, two training seeds' last weights open 74 and 80 of 90 where their averages
    open 86 and 83 (docs/research-log.md, "The four-point candidate on this host, beside eight
    points"). The loss log and validation follow the weights being trained."""
    checkpoint_every: int = 10
    """Write checkpoint.pt every this many epochs (and at the end)."""
    val_every: int = 10
    """Compute the validation loss every this many epochs."""
    device: str = "auto"
    """"auto" (CUDA when present, else CPU), "cpu" or "cuda"."""
    threads: int | None = None
    """CPU threads for torch (None: torch's default, all cores)."""
    precision: str = "float32"
    """Plumbing, not the paper's method: "float32", or "bfloat16": the forward pass under
    ``torch.autocast`` in bfloat16 (the SMT's logits, softmax and decode, and the losses stay
    float32). Fast only where the CPU computes bfloat16 natively (AVX512_BF16, AMX); elsewhere it
    is emulated and slower (``python -m zipdpl bench train`` measures both)."""
    compile: bool = False
    """Plumbing, not the paper's method: run the model's forward pass and the loss through
    ``torch.compile`` (fused kernels: the same arithmetic, equal up to float rounding). The first
    batches of a run compile (minutes on 2 cores; cached on disk for the next run).
    ``python -m zipdpl bench train`` measures what it gains (docs/performance.md)."""
    allow_other_scene: bool = False
    """Train on demos recorded on another scene version than the simulator's (refused by
    default: they would teach motions this simulator does not reward)."""

    def model_config(self) -> ModelConfig:
        return get_variant(self.variant, **self.overrides)

    def name(self) -> str:
        """The model trained (``zipdpl.model.model_name``): "D", or "D+num_points=4"."""
        return model_name(self.model_config())

    def joints_weight(self) -> float:
        """The weight of g_a in g (see ``joint_loss``); 1 without SMT (MSE of the joints)."""
        cfg = self.model_config()
        return float(cfg.bins) if (self.joint_loss == "per_joint" and cfg.use_smt) else 1.0

    def loss_weights(self) -> LossWeights:
        """The weights of g_i, g_p and g_a in g (``image_weight``, ``tactile_weight``,
        ``joints_weight()``)."""
        return LossWeights(self.image_weight, self.tactile_weight, self.joints_weight())

    def averaged_epochs(self) -> int:
        """How many of the last epochs the kept model averages (``average_epochs``; None: a
        fifth of the run, rounded down)."""
        return averaged_epochs(self.average_epochs, self.epochs)

    def schedule(self) -> AlphaSchedule:
        end = self.alpha_end_epoch or max(1, self.epochs // 10)
        return AlphaSchedule(self.alpha_start, self.alpha_end, end)


class TrainingDiverged(RuntimeError):
    """A loss term became NaN or inf; the last good checkpoint is kept."""


# ---- the hooks: where a study plugs into the loop ----------------------------------------------


@dataclass
class Batch:
    """One batch of training windows, as the forward hook sees it."""

    inputs: dict
    """What the model takes: image, tactile, joints (B, T, ...), with the input noise."""
    targets: dict
    """The same windows without noise, and their joint labels ``joints_target``."""
    items: torch.Tensor
    """(B,) the demo (an index into ``dataset``) of each window."""
    starts: torch.Tensor | None
    """(B,) the tick each window starts at (None: whole sequences)."""
    dataset: DemoDataset
    """The training set the windows were cut from."""
    generator: torch.Generator
    """The generator of the input noise (``noise_generator``: on the CPU the run's own, which
    draws the batch order too; on a GPU one there): a hook that draws noise takes from it."""
    noise: tuple
    """(image std, joints std) of the input noise."""


def teacher_forcing(model: DeepPredictiveModel, batch: Batch) -> ModelOutput:
    """The paper's forward pass: the model over whole windows, taking the data's joints at
    every t, from a zero LSTM state."""
    x = batch.inputs
    return model(x["image"], x["tactile"] if model.cfg.use_tactile else None, x["joints"])


def epoch_windows(tc: "TrainConfig", dataset: DemoDataset, gen: torch.Generator) -> tuple:
    """One epoch's training items: (demo indices, window starts or None), shuffled: whole
    sequences (``window`` None, the paper) or windows (``window_starts``)."""
    if tc.window is None:
        return torch.randperm(len(dataset), generator=gen), None
    return window_starts(dataset, tc.window, gen, tc.window_to_end)


@dataclass(frozen=True)
class Hooks:
    """The parts of the loop a study may replace (defaults: the recipe). ``settings`` names what
    the hooks do, as the checkpoint's ``train_config`` records it, so that a run is resumed only
    with the same hooks (e.g. ``{"burn_in": True}``: zipdpl/research/burn_in.py)."""

    forward: Callable[[DeepPredictiveModel, Batch], ModelOutput] = teacher_forcing
    """``f(model, batch)`` -> the model's outputs over the batch."""
    windows: Callable[["TrainConfig", DemoDataset, torch.Generator], tuple] = epoch_windows
    """``f(tc, dataset, generator)`` -> one epoch's (items, starts)."""
    lr: Callable[["TrainConfig", int], float] | None = None
    """``f(tc, epoch)`` -> Adam's learning rate in that epoch (None: ``tc.lr`` throughout)."""
    groups: Callable[[DeepPredictiveModel], list] | None = None
    """``f(model)`` -> Adam's parameter groups, each ``{"params": [...], "lr_scale": x}``: some
    parts at x times the rate (None: one group, every parameter at the rate)."""
    settings: dict = field(default_factory=dict)
    """What the hooks stand for in the run's record (default: nothing changed)."""


# ---- the training loop -------------------------------------------------------------------------


def train(
    tc: TrainConfig,
    resume: bool = False,
    progress_bar: bool = True,
    on_epoch=None,
    hooks: Hooks | None = None,
):
    """Train a model on the demos in ``tc.data``; returns (model, path of the final checkpoint).

    ``resume``: continue from ``tc.out``/checkpoint.pt (same settings required). ``on_epoch``:
    optional ``f(epoch, model, row)`` called after each epoch with the log row (e.g. to record
    attention points for a plot). ``hooks``: a study's changes to the loop (``Hooks``). Raises
    ``TrainingDiverged`` if a loss term turns NaN or inf.
    """
    hooks = Hooks() if hooks is None else hooks
    check_config(tc)
    out = Path(tc.out)
    with run_lock(out):  # one training writes a run folder at a time; it checks the folder first
        ckpt_path, log_path = out / RUN_CHECKPOINT, out / LOG
        device = _setup(tc)
        train_set, val_set = _datasets(tc)
        train_set.to(device)  # on a GPU the batches are made there (``make_batch``)

        torch.manual_seed(tc.seed)  # the initial weights
        model = DeepPredictiveModel(tc.model_config()).to(device)
        params = model.parameters() if hooks.groups is None else hooks.groups(model)
        opt = torch.optim.Adam(params, lr=tc.lr, betas=tuple(tc.betas))
        gen = torch.Generator().manual_seed(tc.seed + 1)  # batch order (and noise on the CPU)
        noise = noise_generator(gen, device, tc.seed)  # the input noise's
        record = _run_record(tc, model, train_set, val_set, hooks)  # what every checkpoint holds
        start, elapsed, average = _resume(
            resume, ckpt_path, log_path, record, model, opt, (gen, noise), tc
        )
        if start >= tc.epochs:
            return _kept(model, average).eval(), ckpt_path

        schedule, weights = tc.schedule(), tc.loss_weights()
        net, forward, loss = update_parts(tc, model, hooks.forward)
        bar = tqdm(
            range(start, tc.epochs), initial=start, total=tc.epochs, disable=not progress_bar
        )
        bar.set_description(f"train {tc.name()}")
        t0 = time.time()
        for epoch in bar:
            # --- the paper's method: one epoch of Adam on g, alpha raised per epoch ---
            alpha = schedule(epoch)
            lr = tc.lr if hooks.lr is None else hooks.lr(tc, epoch)
            for group in opt.param_groups:
                group["lr"] = lr * group.get("lr_scale", 1.0)
            model.train()
            try:
                terms = train_epoch(
                    tc, net, opt, train_set, gen, alpha, weights, forward, loss, hooks.windows,
                    device, noise,
                )  # fmt: skip
            except TrainingDiverged as e:
                bar.close()
                raise _diverged(e, epoch, ckpt_path) from None

            # --- plumbing: the log row, validation, the checkpoint ---
            row = {"epoch": epoch, "alpha": alpha, "lr": lr}
            row.update(terms)
            if val_set is not None and ((epoch + 1) % tc.val_every == 0 or epoch + 1 == tc.epochs):
                row.update(validation_row(model, val_set, alpha, weights))
            row["time"] = round(elapsed + time.time() - t0, 2)
            _append_log(log_path, row)
            bar.set_postfix({k: f"{row[k]:.4g}" for k in ("total", "image", "joints") if k in row})
            if on_epoch is not None:
                on_epoch(epoch, model, row)
            if epoch >= tc.epochs - tc.averaged_epochs():
                average = WeightAverage.add(average, model)
            if (epoch + 1) % tc.checkpoint_every == 0 or epoch + 1 == tc.epochs:
                state = _training_state(model, opt, (gen, noise), epoch + 1, alpha, average)
                save_checkpoint(ckpt_path, {**record, **state})
        bar.close()
        _kept(model, average)
        try:
            plot_log(log_path, out / "loss.png")
        except Exception as e:  # a plot must never lose a finished run
            print(f"could not plot the loss log: {e}", file=sys.stderr)
        return model.eval(), ckpt_path


def batch_loss(
    model,
    batch: Batch,
    alpha: float,
    weights: LossWeights | None = None,
    forward=None,
    loss=None,
):
    """The combined loss g of one batch: the model run over ``batch.inputs`` by ``forward``
    (default ``teacher_forcing``), its predictions compared with ``batch.targets`` (the joint
    predictions with their labels ``joints_target`` where the dataset has them, else with the
    next joints); ``weights``: the terms' weights in g (default: all 1). ``loss``:
    ``combined_loss`` (the default) or its compiled form (``compiled``)."""
    out = (forward or teacher_forcing)(model, batch)
    t = batch.targets
    return (loss or combined_loss)(
        out,
        t["image"],
        t["tactile"],
        t.get("joints_target", t["joints"]),
        alpha,
        smt=getattr(model, "smt", None),
        **(weights or LossWeights()).as_kwargs(),
    )


# ---- the loop's plumbing -----------------------------------------------------------------------


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"device: expected 'auto', 'cpu' or 'cuda', got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' asked for, but torch sees no CUDA device")
    return torch.device(name)


def check_config(tc: TrainConfig):
    """Refuse a ``TrainConfig`` that cannot run, naming the field (before any work)."""
    for name in ("epochs", "batch_size", "checkpoint_every", "val_every"):
        check_int(name, getattr(tc, name))
    check_int("seed", tc.seed, 0)
    check_int("val_demos", tc.val_demos, 0)
    check_int("threads", tc.threads, 1, none=True)
    for name in ("image_noise", "joints_noise"):
        check_number(name, getattr(tc, name), 0, 1)
    for name in ("image_weight", "tactile_weight"):
        check_number(name, getattr(tc, name), 0)
    for name in ("alpha_start", "alpha_end"):
        check_number(name, getattr(tc, name), 0, 1, lo_open=True, hi_open=False)
    check_int("alpha_end_epoch", tc.alpha_end_epoch, 1, none=True, what="epochs")
    check_int("average_epochs", tc.average_epochs, 0, none=True, what="epochs")
    if tc.average_epochs is not None and tc.average_epochs > tc.epochs:
        raise ValueError(
            f"average_epochs: expected at most the run's {tc.epochs} epochs, "
            f"got {tc.average_epochs}"
        )
    if tc.precision not in ("float32", "bfloat16"):
        raise ValueError(f"precision: expected 'float32' or 'bfloat16', got {tc.precision!r}")
    if tc.labels not in LABELS:
        raise ValueError(f"labels: expected one of {LABELS}, got {tc.labels!r}")
    if tc.joint_loss not in ("per_joint", "paper"):
        raise ValueError(f"joint_loss: expected 'per_joint' or 'paper', got {tc.joint_loss!r}")
    check_int("window", tc.window, 2, none=True, what="ticks")
    check_number("lr", tc.lr, 0, 1, lo_open=True)
    betas = tuple(tc.betas) if isinstance(tc.betas, (tuple, list)) else (tc.betas,)
    if len(betas) != 2:
        raise ValueError(f"betas: expected two values (Adam's, e.g. 0.9,0.999), got {tc.betas!r}")
    for b in betas:
        check_number("betas", b, 0, 1, hi_open=True)
    if not str(tc.out).strip():
        raise ValueError("out: expected a run folder, got an empty path")
    tc.model_config()  # the variant and its overrides


def _setup(tc: TrainConfig) -> torch.device:
    """The device and the CPU's settings for the run."""
    device = pick_device(tc.device)
    if tc.threads is not None:
        torch.set_num_threads(tc.threads)
    keep_freed_memory()  # reuse freed activations (zipdpl/perf.py)
    flush_denormals()  # subnormal floats as zero, twice as fast late in a run (zipdpl/perf.py)
    return device


def _datasets(tc: TrainConfig) -> tuple:
    """The training set and the validation set (None with ``val_demos`` 0)."""
    train_files, val_files = split_demos(find_demos(tc.data), tc.val_demos, tc.seed)
    train_set = DemoDataset(train_files, labels=tc.labels, allow_other_scene=tc.allow_other_scene)
    if tc.window is not None and tc.window > train_set.length:
        raise ValueError(
            f"window: {tc.window} ticks is longer than the demos ({train_set.length} ticks)"
        )
    joints, demo_joints = tc.model_config().joints, len(train_set.bounds.joints_lo)
    if joints != demo_joints:
        raise ValueError(
            f"joints: the model takes {joints} joints, the demos in {tc.data} have {demo_joints}"
        )
    other = tc.allow_other_scene
    val_set = DemoDataset(val_files, train_set.bounds, tc.labels, other) if val_files else None
    return train_set, val_set


def _run_record(tc, model, train_set, val_set, hooks: Hooks) -> dict:
    """What every checkpoint of the run holds besides the training state (zipdpl/checkpoint.py)."""
    return {
        "format": "zipdpl-checkpoint",
        "version": zipdpl.__version__,
        "variant": tc.variant,
        "config": config_to_dict(model.cfg),
        "bounds": train_set.bounds.to_dict(),
        "command_offset": train_set.command_offset.clone(),
        "train_config": {**_jsonable(dataclasses.asdict(tc)), **hooks.settings},
        "train_files": [f.name for f in train_set.files],
        "val_files": [f.name for f in val_set.files] if val_set else [],
        "demo_seeds": list(train_set.seeds) + (list(val_set.seeds) if val_set else []),
        "scene_version": train_set.scene_version,
    }


@dataclass
class WeightAverage:
    """The running mean of the weights at the ends of the averaged epochs
    (``TrainConfig.average_epochs``): ``weights`` (a state dict), over ``count`` epochs."""

    weights: dict
    count: int

    @staticmethod
    def add(average: "WeightAverage | None", model) -> "WeightAverage":
        """``average`` with the model's present weights added (a new one where None)."""
        now = _weights(model)
        if average is None:
            return WeightAverage({k: v.clone() for k, v in now.items()}, 1)
        n = average.count + 1
        for k, v in now.items():
            if v.is_floating_point():  # the running mean: m += (w - m) / n
                average.weights[k] += (v - average.weights[k]) / n
        average.count = n
        return average


def _weights(model) -> dict:
    """The model's state dict, detached, on the CPU (what checkpoints and the average hold)."""
    return {k: v.detach().cpu() for k, v in model.state_dict().items()}


def _kept(model, average: "WeightAverage | None"):
    """The model with the weights the run keeps: the average where there is one."""
    if average is not None:
        model.load_state_dict(average.weights)
    return model


def _training_state(model, opt, gens, epoch: int, alpha: float, average=None) -> dict:
    """What a resumed run needs: the weights, Adam's state and the random generators (``gens``:
    the run's and the noise's, ``noise_generator``); with a weight average
    (``TrainConfig.average_epochs``), ``model`` holds the average (the weights the policy loads)
    and ``weights_in_training`` the weights Adam goes on from."""
    gen, noise = gens
    weights = _weights(model)
    state = {
        "model": weights if average is None else average.weights,
        "optimizer": opt.state_dict(),
        "epoch": epoch,
        "alpha": alpha,
        "rng": gen.get_state(),
        "torch_rng": torch.get_rng_state(),
    }
    if noise is not gen:  # a generator of its own on the device
        state["noise_rng"] = noise.get_state()
    if average is not None:
        state["weights_in_training"] = weights
        state["average_count"] = average.count
    return state


def _resume(resume, ckpt_path, log_path, record, model, opt, gens, tc) -> tuple:
    """Load the run's checkpoint into ``model``, ``opt`` and ``gens`` where ``resume`` (its
    settings checked by ``zipdpl.checkpoint.check_resumable``); returns (first epoch to train,
    seconds the run has taken so far, the weight average so far or None)."""
    gen, noise = gens
    if resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        defaults = _jsonable(dataclasses.asdict(TrainConfig()))
        check_resumable(ckpt, ckpt_path, record, defaults, tc.data)
        average = None
        if "weights_in_training" in ckpt:
            count = ckpt.get("average_count")
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise ValueError(
                    f"{ckpt_path}: 'average_count' should be the number of averaged epochs (an "
                    f"integer >= 1) beside 'weights_in_training', got {count!r}: a damaged run; "
                    "--overwrite starts it again"
                )
            average = WeightAverage(ckpt["model"], count)
        model.load_state_dict(ckpt.get("weights_in_training", ckpt["model"]))
        try:
            opt.load_state_dict(ckpt["optimizer"])
            _check_optimizer_shapes(opt)
            gen.set_state(ckpt["rng"])
            torch.set_rng_state(ckpt["torch_rng"])
            if noise is not gen and "noise_rng" in ckpt:  # else (a CPU run's) from its seed
                noise.set_state(ckpt["noise_rng"])
        except (RuntimeError, ValueError, TypeError, KeyError) as e:
            raise ValueError(
                f"{ckpt_path}: its optimizer or random-generator state cannot be restored "
                f"({str(e).splitlines()[0] if str(e) else type(e).__name__}): a damaged run; "
                "--overwrite starts it again"
            ) from None
        start = ckpt["epoch"]
        average = _resumed_with_changes(ckpt.get("train_config", {}), tc, start, average, ckpt_path)
        _truncate_log(log_path, start)
        done = read_log(log_path) if start else []
        return start, (done[-1]["time"] if done else 0.0), average  # the log's time: every part
    if resume:  # a fresh run: no rows of an earlier one (e.g. killed before its first checkpoint)
        killed = " (a run killed before it wrote one: its log is dropped)"
        print(
            f"resume: no checkpoint {ckpt_path}, so training starts from epoch 0"
            + (killed if log_path.exists() else ""),
            flush=True,
        )
    log_path.unlink(missing_ok=True)
    return 0, 0.0, None


def _resumed_with_changes(saved: dict, tc: TrainConfig, start: int, average, path):
    """A run resumed at epoch ``start`` with other ``--epochs``, ``--threads`` or ``--device``
    (``RESUME_FREE``) than it was saved with (``saved``: its ``train_config``): returns the
    weight average to go on with. The epochs move the averaged window (a fifth of the run) and,
    with ``alpha_end_epoch`` None, the end of alpha's ramp: an average begun in another window is
    dropped where the new one has not begun (it begins there), and refused where the new one has
    (its epochs cannot be taken out of the mean or put back in), as is a ramp moved while the run
    is still on it. Another thread count or device is allowed and said: it sums in another order,
    so the run goes on as a different one from there."""
    epochs = saved.get("epochs", tc.epochs)
    if epochs != tc.epochs and tc.epochs > start:  # (none left: ``train`` trains nothing)
        # the run as saved: the same settings but the epochs (the others are checked equal)
        before = dataclasses.replace(tc, epochs=epochs)
        was = epochs - before.averaged_epochs()
        now = tc.epochs - tc.averaged_epochs()
        if was != now and now < start:
            raise ValueError(
                f"{path}: at --epochs {tc.epochs} the kept model averages from epoch {now}, but "
                f"the run trained to epoch {start} averaging from epoch {was} (--epochs {epochs})"
                ": give --epochs so that the new window begins after the epochs already trained, "
                "or train the run again with --overwrite"
            )
        if was != now and average is not None:
            print(
                f"resume: the average of epochs {was}-{start - 1} is dropped; at --epochs "
                f"{tc.epochs} the kept model averages epochs {now}-{tc.epochs - 1}",
                flush=True,
            )
            average = None
        ramp_was, ramp_now = before.schedule().end_epoch, tc.schedule().end_epoch
        if ramp_was != ramp_now and start < max(ramp_was, ramp_now):
            raise ValueError(
                f"{path}: alpha's ramp ends at epoch {ramp_was} in the run (--epochs {epochs}) "
                f"and at {ramp_now} with --epochs {tc.epochs}, and the run is at epoch {start}, "
                f"within it: resume with --alpha-end-epoch {ramp_was}, or after the ramp"
            )
    for flag, name in (("--threads", "threads"), ("--device", "device")):
        if saved.get(name, getattr(tc, name)) != getattr(tc, name):
            print(
                f"resume: the run trained with {flag} {saved.get(name)} and goes on with "
                f"{getattr(tc, name)}: that sums in another order, so from here the run is not "
                "the one that never stopped, bit for bit",
                file=sys.stderr,
                flush=True,
            )
    return average


def make_batch(tc: TrainConfig, dataset: DemoDataset, idx, first, gen, device="cpu") -> Batch:
    """The trainer's batch of demos ``idx`` (windows from ticks ``first``, or whole sequences
    where None): the clean windows as targets, with the input noise of ``tc`` drawn from ``gen``
    as inputs, on ``device``. Where the dataset is kept on the device (``DemoDataset.to``) the
    batch is made there, and ``gen`` must be a generator there (``noise_generator``). ``train``
    and ``bench train`` make their batches here."""
    noise = (tc.image_noise, tc.joints_noise)
    clean = dataset.batch(idx, first, tc.window if first is not None else None)
    noisy = add_noise(clean, *noise, generator=gen)
    return Batch(_to(noisy, device), _to(clean, device), idx, first, dataset, gen, noise)


def _to(batch: dict, device) -> dict:
    return {k: v.to(device) for k, v in batch.items()}


def noise_generator(gen: torch.Generator, device, seed: int) -> torch.Generator:
    """The generator of the run's input noise: on the CPU the run's own ``gen`` (batch order and
    noise from one stream, as always), on a GPU one of its own there, seeded ``seed + 2``. Drawn
    on the CPU, a batch of the paper's setting (18 sequences of 200 frames: 44 million values)
    takes 0.2 s serially, so the 20,000 updates of ``--full`` would spend over an hour making
    noise whatever the GPU does (docs/performance.md). A run on a GPU is thus not the same
    stream as on the CPU, but it is its own: its checkpoints hold this generator's state."""
    if torch.device(device).type == "cpu":
        return gen
    return torch.Generator(device=device).manual_seed(seed + 2)


def update(
    model,
    opt,
    batch: Batch,
    alpha: float,
    weights: LossWeights | None = None,
    forward=None,
    loss=None,
):
    """One Adam step on the combined loss g of ``batch`` (``batch_loss``); returns its terms, or
    raises ``TrainingDiverged`` (before the step) if a term is NaN or inf. ``bench model`` and
    ``bench train`` time this same update."""
    lt = batch_loss(model, batch, alpha, weights, forward, loss)
    terms = lt.as_dict()
    bad = [k for k, v in terms.items() if not np.isfinite(v)]
    if bad:
        raise TrainingDiverged(f"loss term {bad[0]!r} became {terms[bad[0]]}")
    opt.zero_grad(set_to_none=True)
    lt.total.backward()
    opt.step()
    return lt


def train_epoch(
    tc: TrainConfig,
    model,
    opt,
    dataset: DemoDataset,
    gen: torch.Generator,
    alpha: float,
    weights: LossWeights | None = None,
    forward=None,
    loss=None,
    windows=epoch_windows,
    device="cpu",
    noise=None,
) -> dict:
    """One epoch of Adam on g: ``dataset``'s windows of the epoch (``windows``, from ``gen``) in
    batches of ``tc.batch_size``, each made by ``make_batch`` (the input noise from ``noise``,
    default ``gen``: ``noise_generator``) and stepped by ``update``; returns {term: its mean over
    the epoch's windows}, the log's terms. Raises ``TrainingDiverged``. ``train`` runs its epochs
    here (and zipdpl/research/alone.py its arms')."""
    items, starts = windows(tc, dataset, gen)
    sums: dict[str, float] = {}
    for i in range(0, len(items), tc.batch_size):
        idx = items[i : i + tc.batch_size]
        first = None if starts is None else starts[i : i + tc.batch_size]
        batch = make_batch(tc, dataset, idx, first, gen if noise is None else noise, device)
        lt = update(model, opt, batch, alpha, weights, forward, loss)
        for k, v in lt.as_dict().items():
            sums[k] = sums.get(k, 0.0) + v * len(idx)
    return {k: v / len(items) for k, v in sums.items()}


def update_parts(tc: TrainConfig, model: DeepPredictiveModel, forward=teacher_forcing) -> tuple:
    """How ``update`` runs under ``tc``'s plumbing settings: (the model to call, the forward hook,
    the loss function), the model and the loss compiled where ``tc.compile``, the forward under
    bfloat16 autocast where ``tc.precision`` says so. ``train`` and ``bench train`` use it."""
    net, loss = compiled(model) if tc.compile else (model, combined_loss)
    if tc.precision == "bfloat16":
        forward = in_bfloat16(forward, next(model.parameters()).device.type)
    return net, forward, loss


def in_bfloat16(forward, device_type: str = "cpu"):
    """The forward hook ``forward`` under ``torch.autocast`` in bfloat16
    (``TrainConfig.precision``); the loss is computed after, in float32."""

    def run(model, batch):
        with torch.autocast(device_type, dtype=torch.bfloat16):
            return forward(model, batch)

    return run


def compiled(model: DeepPredictiveModel) -> tuple:
    """``TrainConfig.compile`` (plumbing): (the model with its forward compiled, the combined
    loss compiled), for ``update``. The model's parameters are the same tensors (the optimizer and
    checkpoints keep using ``model``). The loss is compiled without alpha and the weights, which
    are applied after (``zipdpl.losses.weigh``), so that alpha's steps do not recompile it."""
    net = torch.compile(model)
    inner = torch.compile(combined_loss)

    def loss(out, image, tactile, joints, alpha, smt=None, **weights):
        return weigh(inner(out, image, tactile, joints, 0.0, smt=smt), alpha, **weights)

    return net, loss


def _diverged(e: TrainingDiverged, epoch: int, ckpt_path: Path) -> TrainingDiverged:
    """``update``'s error, with the epoch and the checkpoint that the run keeps."""
    good = load_checkpoint(ckpt_path)["epoch"] if ckpt_path.exists() else None
    kept = (
        f"the last good checkpoint {ckpt_path} (epoch {good}) is kept"
        if good is not None
        else "no checkpoint had been written yet"
    )
    return TrainingDiverged(f"{e} at epoch {epoch}; {kept}. Try a smaller --lr.")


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
def evaluate_loss(
    model,
    dataset: DemoDataset,
    alpha: float,
    batch_size: int = 18,
    weights: LossWeights | None = None,
) -> dict:
    """Mean loss terms over ``dataset`` without noise, teacher-forced (validation)."""
    model.eval()
    device = next(model.parameters()).device
    sums: dict[str, float] = {}
    for i in range(0, len(dataset), batch_size):
        idx = torch.arange(i, min(i + batch_size, len(dataset)))
        b = _to(dataset.batch(idx), device)
        batch = Batch(b, b, idx, None, dataset, None, (0.0, 0.0))
        lt = batch_loss(model, batch, alpha, weights)
        for k, v in lt.as_dict().items():
            sums[k] = sums.get(k, 0.0) + v * len(idx)
    model.train()
    return {k: v / len(dataset) for k, v in sums.items()}


def validation_row(model, val_set: DemoDataset, alpha: float, weights: LossWeights) -> dict:
    """The log's validation fields: every loss term (``val_total``, ...), the fit in robot
    units, the teacher-forced next-step error of the 7 arm joints beside copying the present
    joints (zipdpl/fit.py measures the same against the expert's commands on fresh trials), and
    the one-tick-ahead errors of the predicted image, tactility and attention points beside their
    baselines (zipdpl/predictions.py): ``val_image_grey`` (``_copy_``, ``_mean_``),
    ``val_tactile_N`` (likewise), ``val_points_px`` (``val_points_copy_px``)."""
    terms = evaluate_loss(model, val_set, alpha, weights=weights)
    row = {f"val_{k}": v for k, v in terms.items()}
    b, o = _teacher_forced(model, val_set)
    err = next_step_joint_error(model, val_set, (b, o))
    row["val_next_step_mrad"] = round(1000 * float(np.mean(err["model"][:7])), 4)
    row["val_copy_mrad"] = round(1000 * float(np.mean(err["copy"][:7])), 4)
    span = val_set.bounds.tactile_hi - val_set.bounds.tactile_lo
    pred = pool([prediction_errors(o, b["image"], b["tactile"], span, val_set.motion_ticks)])
    row.update(log_fields(pred))
    model.train()
    return row


@torch.no_grad()
def _teacher_forced(model, dataset: DemoDataset) -> tuple:
    """(the whole dataset as one batch, the model's outputs over it), teacher-forced."""
    model.eval()
    b = _to(dataset.batch(range(len(dataset))), "cpu")  # the figures are worked out on the CPU
    x = _to(b, next(model.parameters()).device)  # the model's device (on the CPU: the same b)
    out = model(x["image"], x["tactile"] if model.cfg.use_tactile else None, x["joints"])
    return b, out.to("cpu")  # from a model on a GPU, its outputs back


@torch.no_grad()
def next_step_joint_error(model, dataset: DemoDataset, forward=None) -> dict:
    """Teacher-forced next-step joint error in rad (m for the gripper): the mean over demos and
    ticks of |decoded prediction for t+1 - its label| per joint (the label: the joints at t+1,
    or the commands where the dataset's ``labels`` say so), and the same for "copying" the
    joints at t (the error of predicting no motion), the bar a useful model must beat.
    ``forward``: ``_teacher_forced``'s (batch, outputs) where already computed."""
    b, o = _teacher_forced(model, dataset) if forward is None else forward
    span = dataset.bounds.joints_hi - dataset.bounds.joints_lo  # [0, 1] -> rad, m
    target = b.get("joints_target", b["joints"])[:, 1:] * span
    pred = (o.joints[:, :-1] * span - target).abs().mean(dim=(0, 1))  # (8,)
    copy = (b["joints"][:, :-1] * span - target).abs().mean(dim=(0, 1))
    return {"model": pred.tolist(), "copy": copy.tolist()}


# ---- the loss log and its plot (plumbing) ------------------------------------------------------


def _check_optimizer_shapes(opt) -> None:
    """Refuse an optimizer state whose moments do not fit the parameters they are mapped to:
    torch maps a saved state to the parameters by their order alone, so a state saved with the
    parameters in another order would fail (or worse) at the first step."""
    for group in opt.param_groups:
        for i, p in enumerate(group["params"]):
            for name, v in opt.state.get(p, {}).items():
                if torch.is_tensor(v) and v.dim() and v.shape != p.shape:
                    raise ValueError(
                        f"its Adam state's {name!r} for parameter {i} has shape "
                        f"{tuple(v.shape)}, the parameter {tuple(p.shape)} (saved with the "
                        "parameters in another order)"
                    )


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


#: the predictive terms (issue 26's item 3 judges g_i and g_p; the rest are reported beside)
PREDICTIVE_TERMS = ("image", "tactile", "points", "image_step", "points_step")


#: the terms' symbols in the paper's Eq. (TotalLoss), for printing
TERM_SYMBOLS = {
    "image": "g_i", "tactile": "g_p", "points": "g_f", "image_step": "g_i,step",
    "points_step": "g_f,step",
}  # fmt: skip


def fall_over_last(rows: list[dict], share: float = 0.2, terms=PREDICTIVE_TERMS) -> dict:
    """How much each loss term in ``terms`` still falls over the last ``share`` of a run's log
    ``rows`` (``read_log``): {term: (start - end) / start} of the least-squares line through the
    term's values over those epochs (at least 2), start and end being the line's values at their
    first and last epoch. Positive: still falling. A line uses every epoch of the span, where two
    single epochs differ by several per cent from batch to batch. Terms absent from the log are
    left out."""
    check_positive_float("share", share)
    if share > 1:
        raise ValueError(f"share: expected a fraction in (0, 1], got {share!r}")
    if len(rows) < 2:
        raise ValueError(f"rows: expected the log of at least 2 epochs, got {len(rows)}")
    n = max(2, int(round(len(rows) * share)))
    last = rows[-n:]
    ep = np.array([r["epoch"] for r in last], np.float64)
    out = {}
    for k in terms:
        if k not in last[0]:
            continue
        slope, icept = np.polyfit(ep, np.array([r[k] for r in last], np.float64), 1)
        start, end = icept + slope * ep[0], icept + slope * ep[-1]
        out[k] = float((start - end) / start)
    return out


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
    "points_step": "g_f,step points' motion (second head)",
    "image_step": "g_i,step image's change (second head)",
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
        with atomic_path(png_path, Path(png_path).suffix) as tmp:  # the format from the name
            fig.savefig(tmp, dpi=110)
    return ax
