"""The combined loss g and the annealed weight alpha of the attention-point term.

Paper, Section III-D, "Loss Function", Eqs. (TotalLoss)-(FeatureLoss)::

    g   = sum_t { g_i + g_p + g_a + alpha * g_f }
    g_i = 1/(H_i W_i C_i) ||i^_{t+1} - i_{t+1}||^2            image prediction (MSE)
    g_p = 1/(H_p W_p C_p) ||p^_{t+1} - p_{t+1}||^2            tactility prediction (MSE)
    g_a = -1/(M J) sum_l sum_m S(a_{t+1})_l^m log S^(a_{t+1})_l^m   joints after SMT (cross-entropy)
    g_f = 1/K ||f^_t - f^_{t+1}||^2                            attention points

Choices, each stated where a reader would look for it:
- g_a is a cross-entropy: the paper prints it without the minus sign. We compute log S^ from the
  logits with log_softmax (never log(softmax), which underflows to -inf for J = 1000 bins).
- Models without SMT (A, C) predict joint values and use the MSE 1/M ||a^_{t+1} - a_{t+1}||^2.
- g_f compares the *predicted* attention points for t+1 (the decoder's input, from the LSTM at t)
  with the *encoder's* attention points at t+1; neither side is detached, so the loss pulls the
  prediction toward the next points and the encoder toward predictable points. K counts coordinates
  (the paper: K = 2 x 4), so 1/K ||.||^2 is the mean over the coordinates.
- The paper sums over t; we average over t and over the batch. The two differ by the constant T,
  which Adam's step is (up to its epsilon) invariant to, and the mean keeps the figures readable.

``AlphaSchedule`` gives alpha per *epoch*: alpha = 1e-4 at epoch 0, 0.1 from epoch 1000 on,
raised in 10 equal steps on a log scale in between (x 10^(3/10), about x 2, every 100 epochs).
It counts epochs, not batches: a schedule driven by per-batch calls ends several times too early.
"""

from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F

from zipdpl.checks import check_int, check_positive_float, check_positive_int


@dataclass
class LossTerms:
    """The terms of g for one batch (scalars), and their weighted total."""

    image: torch.Tensor
    """g_i, the image prediction error."""
    tactile: torch.Tensor | None
    """g_p, the tactility prediction error; None for variants without tactility. With
    ``ModelConfig.tactile_reading_head`` (not in the paper) the second decoder's reading error
    is added to it."""
    joints: torch.Tensor
    """g_a (cross-entropy over SMT bins) or, without SMT, the MSE of the joint values."""
    points: torch.Tensor
    """g_f, the attention-point term (before the weight alpha)."""
    total: torch.Tensor
    """g = g_i + g_p + g_a + alpha * g_f (+ g_f,step + g_i,step)."""
    points_step: torch.Tensor | None = None
    """Not in the paper, with ``ModelConfig.points_step_head``: g_f,step, the squared error of the
    points' motion head against the encoder's next points (without their gradient); else None.
    It trains that head only, and joins the total with weight 1 (alpha's small start would leave
    Adam's steps to its epsilon)."""
    image_step: torch.Tensor | None = None
    """Not in the paper, with ``ModelConfig.image_step_head``: g_i,step, the squared error of the
    image predicted as the change from the present frame; else None. It trains the change's
    decoder only, and joins the total with weight 1."""

    def as_dict(self) -> dict:
        """Plain floats, for logs and progress bars (None terms left out)."""
        return {k: float(v.detach()) for k, v in vars(self).items() if v is not None}


@dataclass(frozen=True)
class LossWeights:
    """The weights of g's terms in the total, alpha apart (the paper: all 1); what the trainer
    passes to ``combined_loss`` (``zipdpl.train.TrainConfig.loss_weights``)."""

    image: float = 1.0
    """Multiplies g_i."""
    tactile: float = 1.0
    """Multiplies g_p."""
    joints: float = 1.0
    """Multiplies g_a."""

    def as_kwargs(self) -> dict:
        """``combined_loss``'s keyword arguments for these weights."""
        return {
            "image_weight": self.image,
            "tactile_weight": self.tactile,
            "joints_weight": self.joints,
        }


# --- the paper's loss terms -------------------------------------------------------------------


def image_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. (ImgLoss): the squared error, averaged over H_i x W_i x C_i, batch and time."""
    return F.mse_loss(pred, target)


def tactile_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. (TacLoss): the squared error, averaged over H_p x W_p x C_p, batch and time."""
    return F.mse_loss(pred, target)


def smt_joint_loss(logits: torch.Tensor, target_probs: torch.Tensor) -> torch.Tensor:
    """Eq. (AngleLoss) with its minus sign: -1/(M J) sum S(a) log S^(a), averaged over batch, time.

    logits (..., M, J) of the predicted joints; target_probs (..., M, J) = S(a_{t+1}) from
    ``SoftmaxTransform.encode``.
    """
    m, j = logits.shape[-2:]
    # F.cross_entropy with probability targets is -sum_m S^m log_softmax(logits)^m, fused; its mean
    # is over the (batch, time, joint) rows, so dividing by J gives the paper's 1/(M J) sum.
    ce = F.cross_entropy(logits.reshape(-1, j), target_probs.reshape(-1, j))
    return ce / j


def joint_mse_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Joints as values (models without SMT): 1/M ||a^ - a||^2, averaged over batch and time."""
    return F.mse_loss(pred, target)


def point_loss(predicted_points: torch.Tensor, next_points: torch.Tensor) -> torch.Tensor:
    """Eq. (FeatureLoss): 1/K ||f^_{t+1} - f_{t+1}||^2 with K the number of coordinates."""
    return F.mse_loss(predicted_points, next_points)


def step_code(next_joints, joints, step_range: float) -> torch.Tensor:
    """The head's target with joint_output="step": y = 0.5 + (a_{t+1} - a_t) / step_range,
    clipped to [0, 1] (a step beyond the range is learnt as the largest one the head can give).
    Where the input a_t is noisy (training), the target step also carries the way back."""
    return (0.5 + (next_joints - joints) / step_range).clamp(0.0, 1.0)


def combined_loss(
    out,
    image,
    tactile,
    joints,
    alpha: float,
    smt=None,
    joints_weight: float = 1.0,
    image_weight: float = 1.0,
    tactile_weight: float = 1.0,
) -> LossTerms:
    """Eq. (TotalLoss) for one batch of sequences under next-step prediction.

    ``out`` is ``DeepPredictiveModel.forward(image, tactile, joints)`` over the whole sequence
    (B, T, ...): its predictions at t = 0 .. T-2 are compared with the inputs at t+1 = 1 .. T-1.
    ``smt`` is the model's ``SoftmaxTransform`` (``model.smt``) for the SMT variants.
    ``joints_weight`` multiplies g_a in the total (the paper: 1). The trainer's default for SMT
    variants is J, which makes g_a the usual cross-entropy averaged over joints only
    (zipdpl/train.py says why); ``LossTerms.joints`` is always the unweighted g_a.
    ``image_weight`` and ``tactile_weight`` multiply g_i and g_p likewise (the paper: 1; the
    trainer's ``TrainConfig.image_weight``, ``tactile_weight``); the terms stay unweighted.
    """
    if image.shape[1] < 2:
        raise ValueError(
            f"image: expected sequences of T >= 2 steps, got shape {tuple(image.shape)}"
        )
    alpha = float(alpha)
    if not (alpha >= 0 and alpha < float("inf")):
        raise ValueError(f"alpha: expected a finite number >= 0, got {alpha!r}")

    g_i = image_loss(out.image[:, :-1], image[:, 1:])
    g_p = None
    if out.tactile is not None:
        if tactile is None:
            raise ValueError(
                "tactile: the model predicted tactility; expected the target, got None"
            )
        g_p = tactile_loss(out.tactile[:, :-1], tactile[:, 1:])
        if out.tactile_reading is not None:  # not in the paper: the second decoder's reading
            g_p = g_p + tactile_loss(out.tactile_reading[:, :-1], tactile[:, 1:])
    code = joints[:, 1:]  # (B, T-1, M): a_{t+1}, what the head's value y should be
    if out.step_origin is not None:  # joint_output="step" (not in the paper): y codes the step
        code = step_code(code, out.step_origin[:, :-1], out.step_range)
    if out.joint_logits is not None:
        if smt is None:
            raise ValueError("smt: the model uses SMT; pass its SoftmaxTransform (model.smt)")
        with torch.no_grad():
            target = smt.encode(code)  # (B, T-1, M, J) = S(a_{t+1}), or S(coded step)
        g_a = smt_joint_loss(out.joint_logits[:, :-1], target)
    else:
        g_a = joint_mse_loss(out.joint_code[:, :-1], code)
    g_f = point_loss(out.predicted_points[:, :-1], out.points[:, 1:])

    # not in the paper: the second heads (points_step_head, image_step_head), each on inputs
    # without their gradient, against targets without theirs
    g_f_step = g_i_step = None
    if out.step_points is not None:
        g_f_step = point_loss(out.step_points[:, :-1], out.points[:, 1:].detach())
    if out.step_image is not None:
        g_i_step = image_loss(out.step_image[:, :-1], image[:, 1:])

    terms = LossTerms(g_i, g_p, g_a, g_f, None, g_f_step, g_i_step)
    return weigh(terms, alpha, joints_weight, image_weight, tactile_weight)


def weigh(
    terms: LossTerms,
    alpha: float,
    joints_weight: float = 1.0,
    image_weight: float = 1.0,
    tactile_weight: float = 1.0,
) -> LossTerms:
    """``terms`` with their total g = w_i g_i + w_p g_p + w_a g_a + alpha g_f (Eq. TotalLoss,
    the weights 1 in the paper), and the second heads' terms with weight 1 where they are; the
    terms themselves unchanged."""
    total = float(image_weight) * terms.image + float(joints_weight) * terms.joints
    total = total + float(alpha) * terms.points
    if terms.tactile is not None:
        total = total + float(tactile_weight) * terms.tactile
    for extra in (terms.points_step, terms.image_step):  # not in the paper
        if extra is not None:
            total = total + extra
    return replace(terms, total=total)


# --- the annealed weight alpha ----------------------------------------------------------------


class AlphaSchedule:
    """alpha per epoch: ``start`` at epoch 0, ``end`` from ``end_epoch`` on, raised in ``steps``
    equal steps on a log scale in between (the paper: 1e-4 at epoch 0, 0.1 after epoch 1000).

    ``AlphaSchedule()(epoch)`` with the paper's numbers; a shorter run scales the ramp with
    ``end_epoch`` (e.g. ``AlphaSchedule(end_epoch=epochs // 10)`` keeps the paper's proportion of
    1000 in 10,000 epochs).
    """

    def __init__(
        self, start: float = 1e-4, end: float = 0.1, end_epoch: int = 1000, steps: int = 10
    ):
        self.start = check_positive_float("start", start)
        self.end = check_positive_float("end", end)
        self.end_epoch = check_positive_int("end_epoch", end_epoch)
        self.steps = check_positive_int("steps", steps)

    def __repr__(self) -> str:
        return (
            f"AlphaSchedule(start={self.start}, end={self.end}, "
            f"end_epoch={self.end_epoch}, steps={self.steps})"
        )

    def __call__(self, epoch: int) -> float:
        check_int("epoch", epoch, 0)
        if epoch >= self.end_epoch:
            return self.end
        level = (epoch * self.steps) // self.end_epoch  # 0 .. steps-1
        return self.start * (self.end / self.start) ** (level / self.steps)
