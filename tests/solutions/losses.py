"""Solution to notebook 04's exercise (kept out of the notebook)."""


def my_alpha(epoch: int) -> float:
    """The paper's alpha: 1e-4 at epoch 0, 0.1 from epoch 1000 on, 10 log-equal steps between."""
    start, end, end_epoch, steps = 1e-4, 0.1, 1000, 10
    if epoch >= end_epoch:
        return end
    level = epoch // (end_epoch // steps)  # 0 .. 9: one step every 100 epochs
    return start * (end / start) ** (level / steps)
