"""The checkpoint format: what a training run writes and what the policy, evaluation and notebooks
load. One file, so that nothing downstream of training needs the trainer.

    from zipdpl.checkpoint import SHIPPED, load_checkpoint, model_from_checkpoint
    ckpt = load_checkpoint(SHIPPED)           # the shipped model D, read safely
    model, bounds = model_from_checkpoint(ckpt, SHIPPED)

A checkpoint is a dict of plain tensors and Python values (``torch.save``), read back with
``torch.load(weights_only=True)``, so a file from elsewhere cannot run code. Its keys:

- ``format`` ("zipdpl-checkpoint"), ``version`` (of zipdpl), ``variant`` ("A" .. "E"), ``config``
  (the ``ModelConfig`` as a dict), ``model`` (the state dict), ``bounds`` (the training set's
  scaling, ``zipdpl.data.Bounds``), ``epoch``: always there;
- ``command_offset``, ``train_config``, ``train_files``, ``val_files``, ``demo_seeds``,
  ``scene_version``, ``alpha``: written by ``zipdpl.train``;
- ``optimizer``, ``rng``, ``torch_rng``: the states a resumed run needs, dropped by
  ``release_checkpoint`` (a third of the size; what is committed and what the policy loads).

Plumbing, not the paper's method.
"""

import dataclasses
from pathlib import Path

import torch

from zipdpl.atomic import atomic_path
from zipdpl.data import Bounds
from zipdpl.model import DeepPredictiveModel, ModelConfig

RUN_CHECKPOINT = "checkpoint.pt"  # the file name of the latest checkpoint in a run folder
SHIPPED = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints" / "D.pt"
"""The shipped model D: what ``make demo``, ``bench`` and notebook 07 load."""

FORMAT = "zipdpl-checkpoint"
REQUIRED_KEYS = ("format", "version", "variant", "config", "model", "bounds", "epoch")
TRAINING_STATE = ("optimizer", "rng", "torch_rng")  # what a released checkpoint leaves out


def config_to_dict(cfg: ModelConfig) -> dict:
    """A ``ModelConfig`` as plain values (tuples as lists), as stored in a checkpoint."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()}


def config_from_dict(d: dict) -> ModelConfig:
    """The ``ModelConfig`` stored by ``config_to_dict``; unknown fields are refused."""
    names = {f.name for f in dataclasses.fields(ModelConfig)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"checkpoint: unknown model config fields {sorted(unknown)}")
    return ModelConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def save_checkpoint(path, payload: dict) -> Path:
    """Write ``payload`` with torch.save atomically (zipdpl/atomic.py): never half-written."""
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint safely (``weights_only=True``: no code runs) and check its contents."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint file")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # corrupted, truncated, foreign, or containing arbitrary objects
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ValueError(
            f"{path}: not a readable zipdpl checkpoint (corrupted, truncated or foreign): {msg}"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"{path}: not a zipdpl checkpoint (no 'format': '{FORMAT}')")
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise ValueError(f"{path}: checkpoint lacks {missing}")
    return ckpt


def release_checkpoint(src, dst) -> Path:
    """Copy a checkpoint without its optimizer and random-generator states: a third of the size,
    for committing and for the policy (``python -m zipdpl train ... --release DST``); a released
    checkpoint cannot be resumed."""
    ckpt = load_checkpoint(src)
    for k in TRAINING_STATE:
        ckpt.pop(k, None)
    ckpt["released_from"] = str(src)
    return save_checkpoint(dst, ckpt)


def model_from_checkpoint(ckpt: dict, path="checkpoint") -> tuple[DeepPredictiveModel, Bounds]:
    """The model (in eval mode, on CPU) and the data bounds stored in a loaded checkpoint."""
    cfg = config_from_dict(ckpt["config"])
    model = DeepPredictiveModel(cfg)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as e:
        raise ValueError(
            f"{path}: weights do not fit the stored config of variant {ckpt['variant']}: "
            f"{str(e).splitlines()[0]} ..."
        ) from None
    return model.eval(), Bounds.from_dict(ckpt["bounds"])


def checkpoint_name(ckpt: dict) -> str:
    """The model a checkpoint holds: "D", or "D+num_points=8" for a changed variant."""
    from zipdpl.model import VARIANTS

    variant = ckpt["variant"]
    cfg = config_from_dict(ckpt["config"])
    diff = cfg.differences(VARIANTS[variant]) if variant in VARIANTS else {}
    return variant + "".join(f"+{k}={v}" for k, v in sorted(diff.items()))


def as_checkpoint(source) -> tuple[dict, str]:
    """``source`` is a path (read with ``load_checkpoint``) or a checkpoint dict already loaded;
    returns the dict and a name for messages."""
    if isinstance(source, dict):
        return source, str(source.get("released_from", "checkpoint"))
    return load_checkpoint(source), str(source)
