"""Solutions to notebook 07's exercises (kept out of the notebook)."""

import numpy as np
import torch


def my_joint_bounds(x, min_range):
    """Samples (N, C) -> (lo, hi), each (C,): each channel's min..max maps to [0.1, 0.9], with a
    range of at least ``min_range`` centred on the channel's middle."""
    x = np.asarray(x, dtype=np.float64)
    x_min, x_max = x.min(axis=0), x.max(axis=0)  # (C,) per channel, over the samples
    mid = (x_min + x_max) / 2
    half = np.maximum(x_max - x_min, min_range) / 2  # the guard: never a zero range
    half = half / (1 - 2 * 0.1)  # widen: the data's range -> [0.1, 0.9]
    return mid - half, mid + half


@torch.no_grad()
def my_joint_error(model, bounds, demo):
    """Mean |joints predicted for t+1 - joints at t+1| per joint (8,), rad (m for the gripper),
    teacher-forced on the whole demo."""
    image = bounds.scale_image(demo["image"])[None]  # (1, T, 3, 64, 64)
    tactile = bounds.scale_tactile(demo["tactile"], clip=True)[None]  # (1, T, 6, 4, 4)
    joints = bounds.scale_joints(demo["joints"], clip=True)[None]  # (1, T, 8)
    out = model(image, tactile, joints)  # models without tactility ignore it
    predicted = bounds.unscale_joints(out.joints[0, :-1])  # (T-1, 8): made at t, for t+1
    truth = torch.as_tensor(demo["joints"][1:])  # (T-1, 8): the joints at t+1
    return (predicted - truth).abs().mean(dim=0)


def my_update(model, opt, batch, alpha, weights):
    """One training update: teacher forcing over the window, g, backward, one Adam step."""
    from zipdpl.losses import combined_loss

    x, t = batch.inputs, batch.targets
    out = model(x["image"], x["tactile"], x["joints"])  # predictions for t+1, made at t
    g = combined_loss(
        out,
        t["image"],
        t["tactile"],
        t["joints_target"],  # the labels: the commands
        alpha,
        smt=model.smt,
        joints_weight=weights.joints,
        image_weight=weights.image,
        tactile_weight=weights.tactile,
    )
    opt.zero_grad()  # the last update's gradients are gone
    g.total.backward()
    opt.step()
    return g
