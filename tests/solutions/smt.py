"""Solutions to the exercises of notebooks/01_softmax_transformation.ipynb (out of the notebook)."""

import torch


def my_encode(a: torch.Tensor, bins: int, sigma: float) -> torch.Tensor:
    """Eq. (SMT) with bin centres c_j = j / (J - 1): (...) -> (..., bins)."""
    c = torch.arange(bins, dtype=a.dtype) / (bins - 1)  # (J,)
    logits = -((c - a.unsqueeze(-1)) ** 2) / sigma  # (..., J)
    return torch.softmax(logits, dim=-1)


def my_decode_expectation(p: torch.Tensor) -> torch.Tensor:
    """Eq. (iSMT), the paper's decode: sum_j p_j c_j with c_j = j / (J - 1). (..., J) -> (...)."""
    bins = p.shape[-1]
    c = torch.arange(bins, dtype=p.dtype) / (bins - 1)  # (J,)
    return (p * c).sum(-1)
