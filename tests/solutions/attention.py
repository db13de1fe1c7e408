"""Solutions to the exercises of notebooks/02_soft_argmax_attention.ipynb (out of the notebook)."""

import torch


def my_soft_argmax(maps: torch.Tensor, temperature: float) -> torch.Tensor:
    """Maps (K, H, W) -> points (K, 2) as (x, y), pixel centres at (u + 0.5) / W, (v + 0.5) / H."""
    k, h, w = maps.shape
    weights = torch.softmax(maps.reshape(k, h * w) / temperature, dim=-1).reshape(k, h, w)
    xs = (torch.arange(w, dtype=maps.dtype) + 0.5) / w  # (W,)
    ys = (torch.arange(h, dtype=maps.dtype) + 0.5) / h  # (H,)
    x = (weights.sum(1) * xs).sum(-1)  # (K,): sum over rows, then the expected column
    y = (weights.sum(2) * ys).sum(-1)  # (K,)
    return torch.stack([x, y], dim=-1)  # (K, 2)


def my_heatmap(points: torch.Tensor, h: int, w: int, width: float) -> torch.Tensor:
    """Points (K, 2) as (x, y) -> (K, H, W): exp(-d^2 / (2 width^2)) on the pixel centres."""
    xs = (torch.arange(w, dtype=points.dtype) + 0.5) / w  # (W,) column centres
    ys = (torch.arange(h, dtype=points.dtype) + 0.5) / h  # (H,) row centres
    dx2 = (xs[None, None, :] - points[:, 0, None, None]) ** 2  # (K, 1, W)
    dy2 = (ys[None, :, None] - points[:, 1, None, None]) ** 2  # (K, H, 1)
    return torch.exp(-(dx2 + dy2) / (2 * width**2))  # (K, H, W)
