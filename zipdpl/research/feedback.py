"""Feeding back the model's own joints in training, and the free-running joint error.

Not in the paper, measured and not adopted (docs/research-log.md, "Feeding back the model's own
joints"). In training the joints the model takes are always the demonstrator's (teacher forcing,
as the paper); in closed loop they are where the model's own last command sent the arm. Public
trainers of this model family mix predictions into the inputs so that the model learns to run on
its own output. With ``feedback`` F, from t = 1 on the model takes

    joints_in_t = (1 - F) * joints_t + F * prediction_t         (B, M), in [0, 1]

where prediction_t is its own prediction for t, made at t - 1; the gradient flows through it.
F = 0 is teacher forcing. The images and tactility stay the data's. The CNNs still run over all
frames at once; only the LSTM steps through time in Python (the cost: docs/training.md).

    python -m zipdpl feedback --feedback 0.5 --variant D --data data/demos --epochs 300 --seed 0 \\
        --val 0                                          # any flag of python -m zipdpl train

``feedback_hooks(F)`` plugs ``forward_with_feedback`` into ``zipdpl.train.train`` as its forward
hook (``train(tc, hooks=feedback_hooks(0.5))``); validation stays teacher-forced.
``free_running_joint_error`` measures how far the joints drift when they run free
(F = 1), between the teacher-forced error and a closed-loop trial.
"""

import torch

from zipdpl.checks import check_number
from zipdpl.data import DemoDataset
from zipdpl.model import DeepPredictiveModel, ModelOutput
from zipdpl.train import Hooks


def check_feedback(feedback):
    """The share of the model's own prediction must be a number in [0, 1]."""
    check_number("feedback", feedback, 0, 1, hi_open=False)


def forward_with_feedback(
    model: DeepPredictiveModel, image, tactile, joints, feedback: float, state=None
) -> ModelOutput:
    """``model(image, tactile, joints, state)`` over whole sequences (B, T, ...), with the joint
    input from t = 1 on mixed with the model's own prediction (module docstring); the same
    outputs as ``forward``. ``feedback=0`` is ``forward`` itself."""
    check_feedback(feedback)
    if feedback == 0:  # teacher forcing (the paper): the LSTM over all T at once
        return model(image, tactile, joints, state)
    model.check_inputs(image, tactile, joints, sequence=True)
    x, points, features = model.encode(image, tactile, joints)  # x: (B, T, n_in)
    m0, m = 2 * model.cfg.num_points, model.cfg.joints  # the joints sit at x[..., m0 : m0 + m]
    hs, inputs, prediction = [], [], None
    for i in range(x.shape[1]):
        xi, ji = x[:, i : i + 1], joints[:, i : i + 1]  # (B, 1, n_in), (B, 1, M)
        if i > 0:  # the method: (1 - F) x the data + F x the prediction made at i - 1
            ji = (1 - feedback) * ji + feedback * prediction  # (B, 1, M)
            xi = torch.cat([xi[..., :m0], ji, xi[..., m0 + m :]], dim=-1)  # (B, 1, n_in)
        hi, state = model.lstm(xi, state)  # (B, 1, hidden)
        hs.append(hi)
        inputs.append(ji)
        code, _ = model.joint_code(hi)  # (B, 1, M)
        prediction = model.joints_from_code(code, ji)  # (B, 1, M): the joints for i + 1
    h = torch.cat(hs, dim=1)  # (B, T, hidden)
    fed = torch.cat(inputs, dim=1)  # (B, T, M): the joint inputs the LSTM took (steps start there)
    return model.decode(h, state, points, features, fed, tactile, image)


def feedback_hooks(feedback: float) -> Hooks:
    """``zipdpl.train.Hooks`` that train with feedback ``feedback`` (module docstring)."""
    check_feedback(feedback)

    def forward(model, batch):
        x = batch.inputs
        tactile = x["tactile"] if model.cfg.use_tactile else None
        return forward_with_feedback(model, x["image"], tactile, x["joints"], feedback)

    return Hooks(forward=forward, settings={"feedback": float(feedback)})


def main(argv=None) -> int:
    """``python -m zipdpl feedback --feedback F`` and any flag of ``python -m zipdpl train``."""
    from zipdpl import train_cli

    p = train_cli.parser(
        "python -m zipdpl feedback", "Train with feedback: " + __doc__.split("\n")[0]
    )
    p.add_argument(
        "--feedback",
        type=float,
        required=True,
        metavar="F",
        help="share of the model's own joint prediction in its joint input, 0 to 1",
    )
    return train_cli.main(argv, p=p, make_hooks=lambda tc, a: feedback_hooks(a.feedback))


@torch.no_grad()
def free_running_joint_error(model: DeepPredictiveModel, dataset: DemoDataset) -> dict:
    """The joints run free: from t = 1 on the model takes its own joint prediction instead of the
    demo's (``feedback=1``), while the images and tactility stay the demo's. Returns the mean over
    demos and ticks of |prediction for t+1 - joints at t+1| per joint, in rad (m for the gripper),
    and the same for "holding" the joints of t = 0 (a model that never moves). Between the
    teacher-forced error (``zipdpl.train.next_step_joint_error``) and a closed-loop trial: errors
    add up as they would on the robot, but the camera and the fingertips do not see them."""
    model.eval()
    b = dataset.batch(range(len(dataset)))
    tac = b["tactile"] if model.cfg.use_tactile else None
    o = forward_with_feedback(model, b["image"], tac, b["joints"], 1.0)
    span = dataset.bounds.joints_hi - dataset.bounds.joints_lo  # [0, 1] -> rad, m
    target = b["joints"][:, 1:] * span
    pred = (o.joints[:, :-1] * span - target).abs().mean(dim=(0, 1))  # (8,)
    hold = (b["joints"][:, :1] * span - target).abs().mean(dim=(0, 1))
    return {"model": pred.tolist(), "hold": hold.tolist()}
