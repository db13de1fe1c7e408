"""Closed-loop control with a trained model: observation at t in, joint targets for t+1 out, 20 Hz.

Paper, Sec. III: "When the robot executes a motion using the learned model, each data at the
current time is input to the model, and the predicted joint angle data is input to the robot as
commands." One tick of ``Policy.act``:

1. scale the observation with the checkpoint's bounds (the training set's): image /255, tactility
   and joints to [0, 1], clipped there (the robot may stray slightly beyond the demos);
2. ``model.step`` with the LSTM state carried from the previous tick;
3. decode the joints (SMT decode for models B, D, E; the model does it), scale back to rad / m;
4. send them as the next joint targets.

    from zipdpl.policy import Policy
    policy = Policy.from_checkpoint("data/sample/checkpoints/D.pt")
    obs, info = env.reset(seed=1000, options={"bag_state": "ii"})
    policy.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        if terminated or truncated: break
    policy.history[-1]["points"]   # per tick: attention points, predicted points and image, ...

One step of plumbing between the model and the robot (not in the paper): ``command_offset``, the
training set's mean of action_t - label_{t+1}, is added to each target. For the arm it is 0 when
the labels are the commands (the recipe) and below 1.2 mrad when they are the next measured joints
(stiff position servos). For the gripper it is -0.7 mm (scene version 2): the demos command it
shut (0 mm) while its fingers stop on the 3 mm puller, and its label is the measured opening,
which, sent as a target as is, would hold the puller with little force. The offset restores the
demos' command. ``Policy.from_checkpoint(..., use_command_offset=False)`` turns it off for the
experiment.

A second one, off by default: **the warm-up**. For the first ``warmup_ticks`` ticks the robot
holds its pose (the targets are the measured joints, the gripper shut) while the model steps
through the real observations and its LSTM state builds up; from then on its predictions are
sent. It was made for models that predicted the angles themselves, whose first predictions from a
zero state threw the hand off the puller. The recipe's D predicts the step from the present
joints, its first steps stay within a demo's, and the warm-up only cost it time
(docs/research-log.md measures both). The default is 0, every prediction sent from the first
tick, as the paper describes; ``warmup_ticks=5`` gives the old one.

Command smoothing (measured, not adopted) wraps a ``Policy``: zipdpl/research/smoothing.py
(``python -m zipdpl smoothing``, which hands it to ``evaluate(..., policy_wrapper=...)``).
"""

from pathlib import Path

import numpy as np
import torch

from zipdpl.checkpoint import as_checkpoint, model_from_checkpoint
from zipdpl.checks import check_int
from zipdpl.data import Bounds
from zipdpl.model import DeepPredictiveModel

WARMUP_TICKS = 0  # see the module docstring (the warm-up)


def check_trial_warmup(warmup_ticks: int, ticks: int) -> int:
    """Refuse a warm-up of a trial of ``ticks`` ticks that is not an integer >= 0 or that holds
    the robot still for the whole trial (``evaluate``'s and ``demo``'s trials)."""
    check_int("warmup_ticks", warmup_ticks, 0, what="ticks")
    if warmup_ticks >= ticks:
        raise ValueError(
            f"warmup_ticks: expected fewer than a trial's {ticks} ticks, got {warmup_ticks} (the "
            "robot would hold still for the whole trial)"
        )
    return warmup_ticks


def _offset(command_offset) -> torch.Tensor:
    """The command offset as an (8,) float32 tensor (zeros for None)."""
    if command_offset is None:
        return torch.zeros(8)
    if isinstance(command_offset, bool):
        raise ValueError(
            "command_offset: expected the (8,) offset or None, got a bool (to leave a "
            "checkpoint's offset out: Policy.from_checkpoint(..., use_command_offset=False))"
        )
    off = torch.as_tensor(command_offset, dtype=torch.float32)
    if off.shape != (8,) or not torch.isfinite(off).all():
        raise ValueError(
            f"command_offset: expected 8 finite values (7 arm joints in rad, the gripper in m), "
            f"got shape {tuple(off.shape)}"
        )
    return off


class Policy:
    """A trained ``DeepPredictiveModel`` as a 20 Hz controller: ``reset()``, then ``act(obs)``."""

    def __init__(
        self,
        model: DeepPredictiveModel,
        bounds: Bounds,
        command_offset=None,
        keep_history: bool = True,
        name: str = "",
        warmup_ticks: int = WARMUP_TICKS,
        source: str = "",
        predict: bool = True,
    ):
        """``command_offset``: the (8,) offset added to each target (rad, m), as a checkpoint
        stores it; None: no offset. ``source``: where the model came from (a checkpoint's path),
        named when its weights compute NaN or inf. ``predict=False``: each tick computes the
        joints alone, not the image's, tactility's and points' predictions (``output`` then has
        None there; no history is kept): what an evaluation needs, the same actions."""
        self.model = model.eval().cpu()
        self.bounds = bounds
        self.command_offset = _offset(command_offset)  # (8,) float32 tensor
        self.predict = predict
        self.keep_history = keep_history and predict
        self.name = name
        self.source = source or name or "the policy's model"
        self.warmup_ticks = check_int("warmup_ticks", warmup_ticks, 0)
        self.reset()

    @classmethod
    def from_checkpoint(
        cls,
        source,
        variant: str | None = None,
        use_command_offset: bool = True,
        path=None,
        **kwargs,
    ) -> "Policy":
        """``source``: a checkpoint's path (loaded safely, weights only) or a checkpoint dict
        already loaded (``zipdpl.checkpoint.load_checkpoint``; ``path``: the file it was read
        from, for messages). ``variant`` (e.g. "D"), if given, must match.
        ``use_command_offset=False``: send the predictions without the checkpoint's command
        offset (module docstring). Weights that compute NaN or inf are refused here, naming the
        checkpoint, not on a trial's first tick (``check_finite_outputs``)."""
        ckpt, where = as_checkpoint(source)
        if path is not None and isinstance(source, dict):
            where = str(path)
        if variant is not None and ckpt["variant"] != variant:
            raise ValueError(
                f"{where}: checkpoint of variant {ckpt['variant']}, expected {variant}"
            )
        model, bounds = model_from_checkpoint(ckpt, where)
        check_finite_outputs(model, where)
        off = ckpt.get("command_offset") if use_command_offset else None
        name = f"{ckpt['variant']} ({Path(where).name})"
        return cls(model, bounds, off, name=name, source=where, **kwargs)

    def reset(self):
        """Start a new trial: zero LSTM state, empty history."""
        self.state = None
        self.output = None  # the model's outputs of the last tick (``act``)
        self.tick = 0
        self.history: list[dict] = []

    @torch.no_grad()
    def act(self, obs: dict) -> np.ndarray:
        """One control tick: the simulator's observation dict -> (8,) joint targets (rad, m)."""
        for k in ("image", "joints") + (("tactile",) if self.model.cfg.use_tactile else ()):
            if k not in obs:
                raise ValueError(f"obs: missing {k!r}; expected the simulator's observation dict")
        for k in ("joints", "tactile"):  # clipped to [0, 1] below, an inf would pass as 0 or 1
            x = np.asarray(obs.get(k, 0.0))
            if x.dtype.kind in "fc" and not np.isfinite(x).all():
                raise ValueError(
                    f"obs[{k!r}]: contains NaN or inf; expected the simulator's finite readings "
                    f"({'rad, m' if k == 'joints' else 'N'})"
                )
        b = self.bounds
        image = b.scale_image(obs["image"])[None]  # (1, 3, H, W)
        joints = b.scale_joints(obs["joints"], clip=True)[None]  # (1, 8)
        tactile = None
        if self.model.cfg.use_tactile:
            tactile = b.scale_tactile(obs["tactile"], clip=True)[None]  # (1, 6, 4, 4)
        out = self.model.step(image, tactile, joints, self.state, predict=self.predict)
        self.state, self.output = out.state, out  # ``output``: the last tick's ModelOutput
        target = b.unscale_joints(out.joints[0]) + self.command_offset  # (8,) rad, m
        action = target.numpy().astype(np.float32)
        if not np.isfinite(action).all():
            raise ValueError(_not_finite(self.source, self.model, f"on tick {self.tick}"))
        if self.tick < self.warmup_ticks:  # plumbing: hold the pose while the state builds up
            action = np.append(np.asarray(obs["joints"], np.float32)[:7], 0.0).astype(np.float32)
        self.tick += 1
        if self.keep_history:
            self.history.append(
                {
                    "points": out.points[0].numpy().copy(),  # (K, 2) current, image units
                    # the model's predictions: a second head's where it has one
                    "predicted_points": out.prediction("points")[0].numpy().copy(),  # (K, 2)
                    "predicted_image": _uint8(out.prediction("image")[0]),  # (H, W, 3), t+1
                    # the paper's points head and image decoder (the same without second heads)
                    "paper_points": out.predicted_points[0].numpy().copy(),  # (K, 2), t+1
                    "paper_image": _uint8(out.image[0]),  # (H, W, 3), t+1
                    "predicted_tactile": None
                    if out.tactile is None
                    else b.unscale_tactile(out.tactile[0]).numpy(),  # (2, 4, 4, 3) N, t+1
                    "action": action.copy(),
                }
            )
        return action


def _not_finite(source, model, when: str) -> str:
    """The message for weights that computed NaN or inf from finite inputs."""
    largest = max((float(p.detach().abs().max()) for p in model.parameters()), default=0.0)
    return (
        f"{source}: the model computes NaN or inf from finite inputs ({when}): its weights "
        f"(largest |w| {largest:.3g}) are corrupted or altered"
    )


@torch.no_grad()
def check_finite_outputs(model: DeepPredictiveModel, source="checkpoint"):
    """Refuse a model whose weights, finite each, turn a plain observation (every scaled input
    0.5) into NaN or inf: weights scaled or damaged before they were saved pass every check of
    the file and would otherwise stop a trial on its first tick with no file named."""
    cfg = model.cfg
    s = cfg.image_size
    image, joints = torch.full((1, 3, s, s), 0.5), torch.full((1, cfg.joints), 0.5)
    tactile = torch.full((1, 6, 4, 4), 0.5) if cfg.use_tactile else None
    try:  # inputs made here, of the right shape and finite: a refusal inside is the weights'
        out = model.eval().step(image, tactile, joints)
    except ValueError as e:  # e.g. the soft argmax's features: NaN
        raise ValueError(_not_finite(source, model, f"a mid-range observation: {e}")) from None
    tensors = [v for v in vars(out).values() if isinstance(v, torch.Tensor)]
    if not all(bool(torch.isfinite(v).all()) for v in tensors):
        raise ValueError(_not_finite(source, model, "a mid-range observation"))


def _uint8(image) -> np.ndarray:
    """A predicted image (3, H, W) in [0, 1] -> (H, W, 3) uint8, for the history's figures."""
    return (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
