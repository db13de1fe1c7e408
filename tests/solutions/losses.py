"""Solutions to notebook 04's exercises (kept out of the notebook)."""


def my_alpha(epoch: int) -> float:
    """The paper's alpha: 1e-4 at epoch 0, 0.1 from epoch 1000 on, 10 log-equal steps between."""
    start, end, end_epoch, steps = 1e-4, 0.1, 1000, 10
    if epoch >= end_epoch:
        return end
    level = epoch // (end_epoch // steps)  # 0 .. 9: one step every 100 epochs
    return start * (end / start) ** (level / steps)


def my_angle_loss(logits, target):
    """Eq. (AngleLoss) with its minus sign: -1/(M J) sum S log S^, from the logits."""
    import torch

    m, j = logits.shape[-2:]
    log_probs = torch.log_softmax(logits, dim=-1)  # log S^, stable for sure heads
    return -(target * log_probs).sum(dim=(-2, -1)).mean() / (m * j)


def my_point_loss(predicted_points, points):
    """Eq. (FeatureLoss): the prediction made at t against the encoder's points at t+1, the mean
    over the 2K coordinates and the pairs (t, t+1)."""
    return ((predicted_points[:, :-1] - points[:, 1:]) ** 2).mean()


def my_next_mse(predicted, data):
    """Eqs. (ImgLoss) and (TacLoss): the prediction made at t against the data at t+1, the mean
    over the H x W x C elements and the pairs (t, t+1)."""
    return ((predicted[:, :-1] - data[:, 1:]) ** 2).mean()


def my_total_loss(out, image, tactile, joints, alpha, smt):
    """Eq. (TotalLoss) with the paper's weights: g_i + g_p + g_a + alpha g_f, every term the
    prediction made at t against the data at t+1."""
    g = my_next_mse(out.image, image) + alpha * my_point_loss(out.predicted_points, out.points)
    if tactile is not None:  # models C, D, E predict tactility too
        g = g + my_next_mse(out.tactile, tactile)
    if smt is not None:  # SMT: the cross-entropy against S(a_{t+1})
        g = g + my_angle_loss(out.joint_logits[:, :-1], smt.encode(joints[:, 1:]))
    else:  # joints as values: their mean squared error
        g = g + my_next_mse(out.joint_code, joints)
    return g
