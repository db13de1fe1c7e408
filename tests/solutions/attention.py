"""Solution to the exercise of notebooks/02_soft_argmax_attention.ipynb (out of the notebook)."""

import torch


def soft_argmax(maps: torch.Tensor, temperature: float) -> torch.Tensor:
    """Maps (K, H, W) -> points (K, 2) as (x, y), pixel centres at (u + 0.5) / W, (v + 0.5) / H."""
    k, h, w = maps.shape
    weights = torch.softmax(maps.reshape(k, h * w) / temperature, dim=-1).reshape(k, h, w)
    xs = (torch.arange(w, dtype=maps.dtype) + 0.5) / w  # (W,)
    ys = (torch.arange(h, dtype=maps.dtype) + 0.5) / h  # (H,)
    x = (weights.sum(1) * xs).sum(-1)  # (K,): sum over rows, then the expected column
    y = (weights.sum(2) * ys).sum(-1)  # (K,)
    return torch.stack([x, y], dim=-1)  # (K, 2)
