"""Checks for the exercises of notebooks/01_softmax_transformation.ipynb (Eqs. SMT and iSMT).

Each check runs the learner's function against ``zipdpl.smt.SoftmaxTransform`` on several inputs,
including the ends of the range (a = 0 and a = 1), the three sigmas of the notebook and batched
shapes, then prints PASS or FAIL with what was wrong (see ``zipdpl.exercises.run_check``)::

    from zipdpl.exercises.smt import check_encode
    check_encode(my_encode)   # my_encode(a, bins, sigma) -> (..., bins)
"""

import torch

from zipdpl.exercises import CheckFailed, expect_close, run_check
from zipdpl.smt import SoftmaxTransform

SIGMAS = (0.1, 0.01, 0.001)
# Values in [0, 1] with both ends, and the shapes a joint vector takes in the model.
VALUES = (0.0, 0.03, 0.25, 0.5, 0.77, 1.0)
SHAPES = ((), (5,), (2, 3), (2, 4, 8))
# Tolerances with room for float32 arithmetic in the learner's code: with sigma = 0.001 and 7 bins,
# rounding a or the bin centres to float32 moves the probabilities by up to a few 1e-6.
ATOL_ENCODE = 1e-4
ATOL_DECODE = 1e-6


def _inputs(shape, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(shape, generator=g, dtype=torch.float64)
    if a.dim():  # put both ends of the range into every batch
        flat = a.reshape(-1)
        flat[0] = 0.0
        flat[-1] = 1.0
    return a


def _diagnose_encode(got, a, bins, sigma) -> str:
    """Name a common mistake when the learner's encode differs from Eq. SMT; '' if none fits."""
    got = got.double()
    if tuple(got.shape) != (*a.shape, bins):
        return ""
    if (got.sum(-1) - 1).abs().max() > 1e-6:
        return " Hint: each distribution must sum to 1 over the bins (the softmax's denominator)."
    a = a.unsqueeze(-1)  # (..., 1)
    c = torch.linspace(0, 1, bins, dtype=torch.float64)  # (J,) j / (J - 1)
    d2 = (a - c) ** 2  # (..., J)
    wrong = {
        "bin centres j / J (the paper's printed formula); use j / (J - 1), so that 0 and 1 are "
        "bins": -((a - torch.arange(bins, dtype=torch.float64) / bins) ** 2) / sigma,
        "a Gaussian exp(-d^2 / (2 sigma^2)); Eq. SMT divides the squared distance by sigma "
        "itself": -d2 / (2 * sigma**2),
        "the distance |c_j - a| not squared": -(a - c).abs() / sigma,
        "sigma multiplying instead of dividing": -d2 * sigma,
    }
    for label, logits in wrong.items():
        if (got - torch.softmax(logits, dim=-1)).abs().max() < ATOL_ENCODE:
            return f" Hint: this looks like {label}."
    return ""


def check_encode(fn) -> bool:
    """Check ``fn(a, bins, sigma)`` -> Eq. SMT, shape ``a.shape + (bins,)``, against zipdpl.

    Graded on: a single value, vectors and batches (2, 3), (2, 4, 8); a = 0 and a = 1; sigma in
    {0.1, 0.01, 0.001}; bins 1000 and 7; agreement with ``SoftmaxTransform.encode`` to 1e-4.
    """

    def body(fn):
        for bins in (1000, 7):
            for sigma in SIGMAS:
                smt = SoftmaxTransform(bins=bins, sigma=sigma).double()
                cases = [torch.tensor(VALUES, dtype=torch.float64)]
                cases += [_inputs(s, seed=i) for i, s in enumerate(SHAPES)]
                for a in cases:
                    want = smt.encode(a)
                    got = fn(a.clone(), bins, sigma)
                    if not isinstance(got, torch.Tensor):
                        raise CheckFailed(f"expected a torch.Tensor, got {type(got).__name__}")
                    where = f"a of shape {tuple(a.shape)}, bins={bins}, sigma={sigma}"
                    try:
                        expect_close(f"encode({where})", got, want, atol=ATOL_ENCODE)
                    except CheckFailed as e:
                        raise CheckFailed(str(e) + _diagnose_encode(got, a, bins, sigma)) from None

    return run_check("encode, Eq. (SMT)", fn, body)


def check_decode_expectation(fn) -> bool:
    """Check ``fn(p)`` -> Eq. iSMT, the expectation sum_j p_j c_j over the last axis of ``p``.

    Graded on: distributions made by Eq. SMT (a = 0 .. 1, three sigmas, batched shapes) and random
    ones, against ``SoftmaxTransform.decode_expectation`` to 1e-6. The point of the
    exercise is to reproduce the paper's *biased* decode, so zipdpl's unbiased ``decode`` fails it.
    """

    def body(fn):
        for bins in (1000, 7):
            for sigma in SIGMAS:
                smt = SoftmaxTransform(bins=bins, sigma=sigma).double()
                for i, shape in enumerate(((6,), (2, 3), (2, 4, 8))):
                    p = smt.encode(_inputs(shape, seed=10 + i))
                    where = f"p of shape {tuple(p.shape)}, sigma={sigma}"
                    expect_close(
                        f"decode({where})", fn(p.clone()), smt.decode_expectation(p), ATOL_DECODE
                    )
            g = torch.Generator().manual_seed(bins)
            p = torch.softmax(torch.randn(3, 5, bins, generator=g, dtype=torch.float64), -1)
            expect_close(
                "decode(random distributions)",
                fn(p.clone()),
                smt.decode_expectation(p),
                ATOL_DECODE,
            )

    return run_check("decode_expectation, Eq. (iSMT)", fn, body)
