"""Softmax transformation: Eq. (SMT) against numpy, the decode bias, round trips, gradients."""

import numpy as np
import pytest
import torch

from zipdpl.smt import SoftmaxTransform, decode_bias


def numpy_smt(a, bins, sigma):
    """Eq. (SMT) written out directly in numpy, float64: n_j = exp(-|c_j-a|^2/s) / sum_k (...)."""
    c = np.arange(bins) / (bins - 1)
    e = np.exp(-((c[None, :] - np.asarray(a, dtype=np.float64)[:, None]) ** 2) / sigma)
    return e / e.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("sigma", [0.1, 0.01, 0.001])
def test_encode_is_eq_smt(sigma):
    a = np.array([0.0, 0.03, 0.5, 0.77, 1.0])
    smt = SoftmaxTransform(bins=1000, sigma=sigma)
    got = smt.encode(torch.tensor(a, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, numpy_smt(a, 1000, sigma), rtol=1e-9, atol=1e-12)
    got32 = smt.encode(torch.tensor(a, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(got32, numpy_smt(a, 1000, sigma), rtol=1e-3, atol=1e-6)


def test_encode_shapes_and_sums():
    smt = SoftmaxTransform(bins=50, sigma=0.01)
    p = smt.encode(torch.rand(3, 4, 8))
    assert p.shape == (3, 4, 8, 50)
    torch.testing.assert_close(p.sum(-1), torch.ones(3, 4, 8))
    assert smt.decode(p).shape == (3, 4, 8)
    assert smt.encode(torch.tensor(0.3)).shape == (50,)


def test_bin_centres_span_the_range():
    smt = SoftmaxTransform(bins=1000)
    assert smt.centres[0] == 0.0 and smt.centres[-1] == 1.0
    assert len(smt.centres) == 1000


def test_paper_decode_is_biased_as_documented():
    # The numbers quoted in the docstring and notebook 01: ~0.178 at a = 0 for sigma = 0.1.
    smt = SoftmaxTransform(bins=1000, sigma=0.1).double()
    a0 = smt.decode_expectation(smt.encode(torch.tensor([0.0, 1.0], dtype=torch.float64)))
    np.testing.assert_allclose(a0.numpy(), [0.178, 0.822], atol=2e-3)
    # and the expectation is what Eq. (iSMT) says, computed in numpy
    p = numpy_smt([0.0], 1000, 0.1)[0]
    assert a0[0].item() == pytest.approx((p * np.arange(1000) / 999).sum(), abs=1e-12)
    assert decode_bias(0.1)["paper_iSMT"] > 0.17


@pytest.mark.parametrize("sigma", [0.1, 0.01, 0.001])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_round_trip_within_1e3(sigma, dtype):
    smt = SoftmaxTransform(bins=1000, sigma=sigma)
    a = torch.linspace(0, 1, 4001, dtype=dtype)
    err = (smt.decode(smt.encode(a)) - a).abs().max().item()
    assert err < 1e-3, err


def test_decode_is_differentiable():
    smt = SoftmaxTransform(bins=100, sigma=0.01)
    logits = torch.randn(5, 100, requires_grad=True)
    smt.decode(torch.softmax(logits, -1)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0
    a = torch.rand(4, requires_grad=True)
    smt.encode(a).pow(2).sum().backward()
    assert a.grad.abs().sum() > 0


def test_decode_clamps_out_of_map_expectations():
    # A distribution piled on bin 0 has expectation 0 < m(0): decode clamps to 0, not below.
    smt = SoftmaxTransform(bins=100, sigma=0.1)
    p = torch.zeros(2, 100)
    p[0, 0] = 1.0
    p[1, -1] = 1.0
    assert smt.decode(p).tolist() == [0.0, 1.0]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda():
    smt = SoftmaxTransform().cuda()
    a = torch.rand(10, device="cuda")
    assert (smt.decode(smt.encode(a)) - a).abs().max() < 1e-3
