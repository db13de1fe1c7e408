"""Solutions to notebook 06's exercises (kept out of the notebook)."""

import numpy as np


def my_load(tactile) -> np.ndarray:
    """Readings (..., 2, 4, 4, 3) in N -> fingertip load (...) in N, the pads' net force."""
    s = np.asarray(tactile, dtype=np.float64).sum(axis=(-3, -2))  # (..., finger, axis)
    shear = s[..., :, 1:].sum(-2)  # (..., 2): both pads' shear adds up
    squeeze = s[..., 0, 0] - s[..., 1, 0]  # opposite pads: only the difference is left
    return np.sqrt((shear**2).sum(-1) + squeeze**2)


def my_is_standing(tactile) -> bool:
    """First reading (2, 4, 4, 3) -> True if the puller stands (state ii).

    A lying puller presses a patch stretched along the pad's columns (across the fingers' length);
    a standing one a patch stretched along the rows (toward the fingertips): compare the normal
    force's spread over rows and over columns.
    """
    n = np.asarray(tactile, dtype=np.float64)[..., 0].sum(0)  # (4, 4), both pads
    w = n / n.sum()
    idx = np.arange(4)
    p_row, p_col = w.sum(1), w.sum(0)
    var_row = (p_row * (idx - (p_row * idx).sum()) ** 2).sum()
    var_col = (p_col * (idx - (p_col * idx).sum()) ** 2).sum()
    return bool(var_row > var_col)
