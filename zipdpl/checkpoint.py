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
- ``optimizer``, ``rng``, ``torch_rng`` (and ``noise_rng``, the input noise's generator of a run
  on a GPU: ``zipdpl.train.noise_generator``): the states a resumed run needs, and, where the run
  averages its weights (``TrainConfig.average_epochs``; ``model`` is then the average),
  ``weights_in_training`` and ``average_count``: all dropped by ``release_checkpoint`` (a third
  of the size; what is committed and what the policy loads).

``load_checkpoint`` checks what it reads before anything uses it, and names the file and the key in
every refusal: a file that is not torch's zip format, one whose bytes fail the zip's CRC-32 checks
(damaged after it was written: torch.load itself would read a flipped byte as a wrong weight), one
holding Python objects beyond tensors and plain values (never loaded: a pickle can run code), a
``model`` that is not a dict of finite floating-point tensors, a ``command_offset`` that is not 8
finite values, a ``variant`` that its ``config`` contradicts (labelled A, configured as D).

Plumbing, not the paper's method.
"""

import dataclasses
import pickle
import re
import zipfile
from pathlib import Path

import torch

from zipdpl.atomic import atomic_path
from zipdpl.data import Bounds
from zipdpl.model import VARIANTS, DeepPredictiveModel, ModelConfig, model_name

RUN_CHECKPOINT = "checkpoint.pt"  # the file name of the latest checkpoint in a run folder
SHIPPED = Path(__file__).resolve().parents[1] / "data" / "sample" / "checkpoints" / "D.pt"
"""The shipped model D: what ``make demo``, ``bench`` and notebook 08 load."""

FORMAT = "zipdpl-checkpoint"
REQUIRED_KEYS = ("format", "version", "variant", "config", "model", "bounds", "epoch")
TRAINING_STATE = (
    "optimizer",
    "rng",
    "torch_rng",
    "noise_rng",
    "weights_in_training",
    "average_count",
)
"""What a released checkpoint leaves out: what only a resumed run reads."""


def averaged_epochs(average_epochs: int | None, epochs: int) -> int:
    """How many of a run's last epochs its kept model averages: ``average_epochs``, or a fifth of
    the ``epochs`` (rounded down) where it is None, the recipe's (``TrainConfig.average_epochs``;
    here so that a released checkpoint's record can be read without the trainer)."""
    return epochs // 5 if average_epochs is None else average_epochs


def config_to_dict(cfg: ModelConfig) -> dict:
    """A ``ModelConfig`` as plain values (tuples as lists), as stored in a checkpoint."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()}


ABSENT_CONFIG = {
    "joint_output": "angle",
    "tactile_output": "reading",
    "tactile_step_range": 1.0,
    "decoder_features": False,
    "decoder_features_detached": False,
    "tactile_reading_head": False,
    "tactile_step_detached": False,
    "points_output": "points",
    "points_step_range": 1.0,
    "encoder_padding": "zeros",
    "map_grid": 0,
    "feature_encoder": "shared",
    "decoder_features_pool": 0,
    "points_step_head": False,
    "image_step_head": False,
}
"""ModelConfig fields added after checkpoints were saved, and what a checkpoint without one did
(before ``joint_output`` there was only the paper's angle output; before ``tactile_output``, the
reading itself, where ``tactile_step_range`` is not read; before ``decoder_features``, the
weighted maps alone, and nothing to detach; before ``points_output``, the points themselves;
before ``encoder_padding``, zero padding; before ``map_grid``, no grid; before
``feature_encoder``, the feature maps from the attention's CNN; before
``decoder_features_pool``, the maps as they are at their own cells)."""


def config_from_dict(d: dict) -> ModelConfig:
    """The ``ModelConfig`` stored by ``config_to_dict``; unknown fields are refused."""
    names = {f.name for f in dataclasses.fields(ModelConfig)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"checkpoint: unknown model config fields {sorted(unknown)}")
    d = {**ABSENT_CONFIG, **d}
    return ModelConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


def save_checkpoint(path, payload: dict) -> Path:
    """Write ``payload`` with torch.save atomically (zipdpl/atomic.py): never half-written."""
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint safely (``weights_only=True``: no code runs) and check its contents
    (``check_contents``)."""
    path = Path(path)
    if path.is_dir():
        found = " (it holds a run's checkpoint.pt)" if (path / "checkpoint.pt").is_file() else ""
        raise ValueError(
            f"{path}: a folder{found}; expected a checkpoint file, e.g. {path}/checkpoint.pt"
        )
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint file")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive
        with open(path, "rb") as f:
            head = f.read(16)
        raise ValueError(
            f"{path}: not a readable zipdpl checkpoint (corrupted, truncated or foreign): not the "
            f"zip archive that torch.save writes (it begins {head!r})"
        )
    try:  # torch.load does not check the zip's CRCs: a flipped byte would load as a wrong weight
        with zipfile.ZipFile(path) as z:
            damaged = z.testzip()  # reads each member once: a small cost beside torch.load
    except Exception as e:  # a member that cannot be read at all
        raise ValueError(
            f"{path}: not a readable zipdpl checkpoint (corrupted, truncated or foreign): {e}"
        ) from None
    if damaged is not None:
        raise ValueError(
            f"{path}: corrupted: its member {damaged!r} fails the zip's CRC-32 check (its bytes "
            "changed after torch.save wrote them: a damaged disk, copy or download, or an edit); "
            "copy it again or train it again"
        )
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:  # objects beyond tensors and plain values: refused
        found = re.search(r"GLOBAL (\S+)", str(e))
        what = f" ({found.group(1)})" if found else ""
        raise ValueError(
            f"{path}: not a readable zipdpl checkpoint: it holds Python objects{what} beyond "
            "tensors and plain values, which loading could run as code: refused (a file from an "
            "untrusted source must not be loaded by any other means either). A checkpoint that "
            "python -m zipdpl train wrote holds none"
        ) from None
    except Exception as e:  # corrupted or truncated
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ValueError(
            f"{path}: not a readable zipdpl checkpoint (corrupted, truncated or foreign): {msg}"
        ) from None
    return check_contents(ckpt, path)


def check_contents(ckpt, path="checkpoint") -> dict:
    """Refuse a checkpoint dict whose contents the policy, evaluation or a resumed run could not
    use, naming ``path`` and the key; returns ``ckpt``. ``load_checkpoint`` calls it."""
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"{path}: not a zipdpl checkpoint (no 'format': '{FORMAT}')")
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise ValueError(f"{path}: checkpoint lacks {missing}")
    variant, config = ckpt["variant"], ckpt["config"]
    if variant not in VARIANTS:
        raise ValueError(f"{path}: 'variant' is {variant!r}, expected one of {sorted(VARIANTS)}")
    if not isinstance(config, dict):
        raise ValueError(f"{path}: 'config' should be a dict, got {type(config).__name__}")
    epoch = ckpt["epoch"]
    if isinstance(epoch, bool) or not isinstance(epoch, int) or epoch < 0:
        raise ValueError(f"{path}: 'epoch' should be an integer >= 0, got {epoch!r}")
    weights = ckpt["model"]
    if not isinstance(weights, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()
    ):
        raise ValueError(
            f"{path}: 'model' should be a state dict (parameter name -> tensor), got "
            f"{type(weights).__name__}"
        )
    for k, v in weights.items():
        if not v.dtype.is_floating_point:  # load_state_dict would cast it without a word
            raise ValueError(
                f"{path}: weights {k!r} are stored as {v.dtype}; expected floating point (float32, "
                "as training writes them): an altered checkpoint"
            )
        if not torch.isfinite(v).all():
            raise ValueError(f"{path}: weights {k!r} contain NaN or inf")
    if not isinstance(ckpt["bounds"], dict):
        raise ValueError(f"{path}: 'bounds' should be a dict of tensors")
    off = ckpt.get("command_offset")
    if off is not None:
        ok = isinstance(off, torch.Tensor) and off.dtype.is_floating_point
        if not ok or tuple(off.shape) != (8,) or not torch.isfinite(off).all():
            shape = tuple(off.shape) if isinstance(off, torch.Tensor) else type(off).__name__
            raise ValueError(
                f"{path}: 'command_offset' should be 8 finite floats (7 arm joints in rad, the "
                f"gripper in m), got {shape}" + (" with NaN or inf" if shape == (8,) else "")
            )
    _check_variant(ckpt, path)
    try:  # the model it describes: refused here, named, not later as a traceback
        config_from_dict(config)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: its model 'config' cannot be built ({e})") from None
    return ckpt


VARIANT_FIELDS = ("use_smt", "use_tactile", "tactile_encoder")
"""The ModelConfig fields in which the paper's models A-E differ."""


def _check_variant(ckpt: dict, path):
    """The config must be the variant's in ``VARIANT_FIELDS``, apart from what the run's
    ``train_config`` says it overrode (``--set use_smt=False``)."""
    variant, config = ckpt["variant"], ckpt["config"]
    train_config = ckpt.get("train_config")
    overrides = train_config.get("overrides", {}) if isinstance(train_config, dict) else {}
    want = VARIANTS[variant]
    for name in VARIANT_FIELDS:
        if name == "tactile_encoder" and not config.get("use_tactile", True):
            continue  # no tactility: the encoder is not built
        expected = overrides.get(name, getattr(want, name))
        if name in config and config[name] != expected:
            raise ValueError(
                f"{path}: labelled variant {variant}, but its config has {name}={config[name]!r} "
                f"where variant {variant} has {expected!r}: a mislabelled or altered checkpoint"
            )


ABSENT_MEANS = {
    "window_to_end": False,
    "burn_in": False,
    "lr_schedule": "constant",
    "feedback": 0.0,
    "image_weight": 1.0,
    "tactile_weight": 1.0,
    "compile": False,
    "precision": "float32",
    "average_epochs": 0,
    "window": None,
    "labels": "next_joints",
    "joint_loss": "paper",
}
"""Training settings that a checkpoint's ``train_config`` may lack, and what a run without them
did: ``window_to_end``, ``image_weight``, ``tactile_weight``, ``compile``, ``precision``,
``average_epochs``, ``window`` (whole sequences), ``labels`` (the next joints) and
``joint_loss`` (g_a as the paper prints it) were added after runs were saved, each with another
default than the one it stood for; the others are studies (zipdpl/research/) whose hooks record
them, and a run that records none used none."""
RESUME_FREE = ("epochs", "device", "threads", "out")
"""Training settings that a resumed run may change: ``zipdpl.train`` checks what the epochs
move (the averaged window, alpha's ramp) and says where another thread count or device makes
the rest of the run another one than the run that never stopped."""
MOVED_TO_CONFIG = ("joint_output",)
"""Settings that older runs kept in ``train_config`` and that the model's config holds now
(compared there)."""


def check_resumable(ckpt: dict, path, record: dict, defaults: dict, data) -> None:
    """Refuse to resume the run of checkpoint ``ckpt`` (read from ``path``) as the run that
    ``record`` describes (``variant``, ``config``, ``train_config`` and ``scene_version`` as
    ``zipdpl.train`` writes them; ``defaults``: ``TrainConfig()``'s fields, what a setting that
    the saved run lacks meant then; ``data``: the demo folder, for messages) unless it is the same
    run: the same model, the same settings except ``RESUME_FREE``, demos of the same scene."""
    if "optimizer" not in ckpt:
        raise ValueError(f"{path}: a released checkpoint (no optimizer state) cannot resume")
    saved_cfg, cfg = config_from_dict(ckpt["config"]), config_from_dict(record["config"])
    if saved_cfg != cfg or ckpt["variant"] != record["variant"]:
        raise ValueError(
            f"{path}: the run there is variant {ckpt['variant']} with {saved_cfg.differences()}; "
            f"you asked for variant {record['variant']} with {cfg.differences()} (a run of "
            "an older recipe's defaults is named by what it changes in today's): use another "
            "--out (runs= for zipdpl.experiment), delete that folder to train it again, or the "
            "same settings"
        )
    saved = {**defaults, **ABSENT_MEANS, **ckpt.get("train_config", {})}
    now = {**ABSENT_MEANS, **record["train_config"]}
    keys = (set(now) | set(saved)) - set(RESUME_FREE) - set(MOVED_TO_CONFIG)
    changed = {k: (saved.get(k), now.get(k)) for k in sorted(keys) if saved.get(k) != now.get(k)}
    if changed:
        raise ValueError(f"{path}: cannot resume with changed settings {changed} (saved, asked)")
    if ckpt.get("scene_version") != record["scene_version"]:
        raise ValueError(
            f"{path}: the run there trained on demos of scene version "
            f"{ckpt.get('scene_version')!r}, {data} holds scene version "
            f"{record['scene_version']!r}: use another --out, or --overwrite to start again"
        )


RELEASE_WEIGHTS = ("kept", "last")
"""What ``release_checkpoint`` writes as ``model``: "kept", the checkpoint's own ``model`` (the
average, where the run averages its weights); "last", the weights at the end of the run's last
epoch (``weights_in_training``: an averaging run's other arm, for a paired comparison)."""


def release_checkpoint(src, dst, weights: str = "kept") -> Path:
    """Copy a checkpoint without its optimizer and random-generator states: a third of the size,
    for committing and for the policy (``python -m zipdpl train ... --release DST``); a released
    checkpoint cannot be resumed. ``weights`` (``RELEASE_WEIGHTS``) picks the weights it holds."""
    if weights not in RELEASE_WEIGHTS:
        raise ValueError(f"weights: expected one of {RELEASE_WEIGHTS}, got {weights!r}")
    ckpt = load_checkpoint(src)
    if weights == "last" and "weights_in_training" in ckpt:
        ckpt["model"] = ckpt["weights_in_training"]
    elif weights == "last" and "optimizer" not in ckpt:
        saved = ckpt.get("train_config", {})
        absent = ABSENT_MEANS["average_epochs"]  # a run saved before the average: none
        averaged = averaged_epochs(saved.get("average_epochs", absent), saved.get("epochs", 0))
        if averaged:  # a released average: the last weights are gone
            raise ValueError(
                f"{src}: its model is the average of {averaged} epochs and it holds no "
                f"'weights_in_training' (a released checkpoint); expected the run's own checkpoint"
            )
    # otherwise ``model`` is the last weights already: a run without an average, or one whose
    # average has not begun
    for k in TRAINING_STATE:
        ckpt.pop(k, None)
    ckpt["released_from"] = str(src) + ("" if weights == "kept" else f" ({weights} weights)")
    return save_checkpoint(dst, ckpt)


def model_from_checkpoint(ckpt: dict, path="checkpoint") -> tuple[DeepPredictiveModel, Bounds]:
    """The model (in eval mode, on CPU) and the data bounds stored in a loaded checkpoint (its
    contents checked again: ``ckpt`` may be a dict that was changed after loading)."""
    check_contents(ckpt, path)
    try:
        cfg = config_from_dict(ckpt["config"])
        bounds = Bounds.from_dict(ckpt["bounds"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None
    model = DeepPredictiveModel(cfg)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as e:
        raise ValueError(
            f"{path}: weights do not fit the stored config of variant {ckpt['variant']}: "
            f"{str(e).splitlines()[0]} ..."
        ) from None
    return model.eval(), bounds


def checkpoint_name(ckpt: dict) -> str:
    """The model a checkpoint holds: "D", or "D+num_points=4" for a changed variant
    (``zipdpl.model.model_name``; the paper's own joint output is "D+joint_output=angle")."""
    return model_name(config_from_dict(ckpt["config"]))


def as_checkpoint(source) -> tuple[dict, str]:
    """``source`` is a path (read with ``load_checkpoint``) or a checkpoint dict already loaded;
    returns the dict and a name for messages (its path, or "a loaded checkpoint")."""
    if isinstance(source, dict):
        return source, "a loaded checkpoint"
    return load_checkpoint(source), str(source)
