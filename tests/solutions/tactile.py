"""Solution to notebook 03's exercise (kept out of the notebook)."""

import torch


def my_to_channels(readings: torch.Tensor) -> torch.Tensor:
    """(..., 2, 4, 4, 3) = (..., finger, row, col, axis) -> (..., 6, 4, 4), finger * 3 + axis."""
    x = readings.movedim(-1, -3)  # (..., finger, axis, row, col)
    return x.reshape(*readings.shape[:-4], 6, 4, 4)  # (..., 6, 4, 4)
