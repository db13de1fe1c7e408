"""Softmax transformation (SMT): joint angles as sparse distributions over J bins.

Paper, Section III-C, "Joint Prediction using Softmax Transformation (SMT)". One joint angle
a in [0, 1] becomes J neurons (Eq. SMT)::

    n_j^a = exp(-|c_j - a|^2 / sigma) / sum_k exp(-|c_k - a|^2 / sigma)

and the model's softmax output is turned back into a joint command by an expectation (Eq. iSMT)::

    a = sum_j n_j^a * c_j

The paper writes the bin positions as c_j = j / J. We place them at c_j = j / (J - 1),
j = 0 .. J-1, so that both ends of the range, 0 and 1, are bins (with J = 1000 the two choices
differ by at most 1e-3 of the range). ``SoftmaxTransform.centres`` holds them.

The pitfall this file teaches: note that sigma divides the *squared* distance, so the "Gaussian" has
a standard deviation of sqrt(sigma / 2), about 0.22 of the range for the paper's sigma = 0.1.
Near the ends of the range a large part of it is cut off, and Eq. iSMT is biased toward the
middle: encoding a = 0 and decoding gives ~0.18. A robot driven by that decode cannot reach its
joint limits.
``decode_expectation`` keeps the paper's formula as it is; ``decode`` (the default) removes the
bias: the map a -> E[c | S(a)] is smooth and strictly increasing, so we tabulate it once and invert
it by linear interpolation. Round trips ``decode(encode(a))`` are then within 1e-3 of ``a`` over
all of [0, 1] (tested for sigma in {0.1, 0.01, 0.001}, J = 1000).

Run ``python -m zipdpl.smt`` to print the bias of both decodes.
"""

import torch
from torch import nn

from zipdpl.checks import check_positive_float, check_positive_int, check_tensor


class SoftmaxTransform(nn.Module):
    """Encode values in [0, 1] as distributions over ``bins`` and decode them back.

    Works on any leading shape, on CPU and CUDA (``.to(device)`` moves the bin centres and the
    inversion table), and is differentiable in both directions.

    Args:
        bins: J, the number of neurons per joint (the paper: 1000).
        sigma: the paper's sigma, which divides the squared distance (the paper: 0.1).
        table_size: points of the tabulated map a -> E[c | S(a)] used by the unbiased ``decode``.
    """

    def __init__(self, bins: int = 1000, sigma: float = 0.1, table_size: int = 4097):
        super().__init__()
        self.bins = check_positive_int("bins", bins)
        if bins < 2:
            raise ValueError(f"bins: expected an integer >= 2 (both ends of [0, 1]), got {bins!r}")
        self.sigma = check_positive_float("sigma", sigma)
        check_positive_int("table_size", table_size)
        centres = torch.linspace(0.0, 1.0, bins, dtype=torch.float64)  # (J,) c_j = j / (J - 1)
        self.register_buffer("centres", centres, persistent=False)  # float64; cast at use
        # The map m(a) = E[c | S(a)], tabulated in float64 on a uniform grid of a over [0, 1].
        a_grid = torch.linspace(0.0, 1.0, table_size, dtype=torch.float64)  # (N,)
        m_grid = (self._encode(a_grid, centres) * centres).sum(-1)  # (N,)
        if not bool((m_grid[1:] > m_grid[:-1]).all()):  # holds for every sigma > 0; checked anyway
            raise ValueError(f"sigma={sigma}: the expectation map is not increasing; cannot invert")
        self.register_buffer("a_grid", a_grid, persistent=False)
        self.register_buffer("m_grid", m_grid, persistent=False)

    def extra_repr(self) -> str:
        return f"bins={self.bins}, sigma={self.sigma}"

    # --- the paper's method -------------------------------------------------------------------

    def _encode(self, a: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        # Eq. (SMT): a softmax over bins of -(c_j - a)^2 / sigma.
        logits = a.unsqueeze(-1) - centres  # (..., J): a - c_j
        if not logits.requires_grad:  # in place saves two passes over (..., J) in training
            logits = logits.square_().mul_(-1.0 / self.sigma)
        else:
            logits = logits.square().mul(-1.0 / self.sigma)
        return torch.softmax(logits, dim=-1)

    def encode(self, a: torch.Tensor) -> torch.Tensor:
        """Eq. (SMT): values ``a`` in [0, 1] of any shape (...) -> probabilities (..., bins)."""
        check_tensor("a", a, unit_range=True)
        return self._encode(a, self.centres.to(a.dtype))

    def decode_expectation(self, p: torch.Tensor) -> torch.Tensor:
        """Eq. (iSMT), the paper's decode: the expectation sum_j p_j c_j. (..., bins) -> (...).

        Biased toward the middle of the range (see the module docstring); kept for teaching.
        """
        self._check_probs(p)
        return (p * self.centres.to(p.dtype)).sum(-1)

    def decode(self, p: torch.Tensor) -> torch.Tensor:
        """Unbiased decode, the default: probabilities (..., bins) -> values (...) in [0, 1].

        Takes the paper's expectation m = sum_j p_j c_j and returns the a with E[c | S(a)] = m,
        read off the tabulated, strictly increasing map by linear interpolation. Expectations
        beyond the map's ends (possible for distributions not made by ``encode``) clamp to 0 or 1.
        """
        m = self.decode_expectation(p)
        return self._invert(m)

    # --- plumbing -----------------------------------------------------------------------------

    def _invert(self, m: torch.Tensor) -> torch.Tensor:
        m_grid = self.m_grid.to(m.dtype)
        a_grid = self.a_grid.to(m.dtype)
        flat = m.reshape(-1)
        # Index i with m_grid[i-1] < m <= m_grid[i], clamped to a valid segment [i-1, i].
        i = torch.searchsorted(m_grid, flat.detach().contiguous()).clamp(1, len(m_grid) - 1)
        m0, m1 = m_grid[i - 1], m_grid[i]
        a0, a1 = a_grid[i - 1], a_grid[i]
        w = ((flat - m0) / (m1 - m0)).clamp(0.0, 1.0)  # differentiable in m
        return (a0 + w * (a1 - a0)).reshape(m.shape)

    def _check_probs(self, p: torch.Tensor) -> None:
        check_tensor("p", p)
        if p.dim() < 1 or p.shape[-1] != self.bins:
            raise ValueError(
                f"p: expected probabilities with a last dimension of bins={self.bins}, "
                f"got shape {tuple(p.shape)}"
            )


def decode_bias(sigma: float, bins: int = 1000, points: int = 1001) -> dict:
    """Largest |decode(encode(a)) - a| over a grid of a in [0, 1], for both decodes."""
    smt = SoftmaxTransform(bins=bins, sigma=sigma).double()
    a = torch.linspace(0, 1, points, dtype=torch.float64)
    p = smt.encode(a)
    return {
        "sigma": sigma,
        "paper_iSMT": (smt.decode_expectation(p) - a).abs().max().item(),
        "unbiased": (smt.decode(p) - a).abs().max().item(),
    }


if __name__ == "__main__":
    print(f"{'sigma':>8} {'max error, Eq. iSMT':>20} {'max error, decode':>18}")
    for s in (0.1, 0.01, 0.001):
        r = decode_bias(s)
        print(f"{s:>8} {r['paper_iSMT']:>20.4f} {r['unbiased']:>18.2e}")
