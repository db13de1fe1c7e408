"""The checks of notebook 01's exercises: the solutions pass them, plausible wrong answers fail."""

import torch
from solutions import smt as solutions

from zipdpl.exercises.smt import check_decode_expectation, check_encode
from zipdpl.smt import SoftmaxTransform


def test_solutions_pass(capsys):
    assert check_encode(solutions.my_encode)
    assert check_decode_expectation(solutions.my_decode_expectation)
    assert capsys.readouterr().out.count("[PASS]") == 2


def test_stub_is_not_done_yet(capsys):
    def stub(*args):
        raise NotImplementedError

    assert not check_encode(stub)
    assert not check_decode_expectation(stub)
    assert "not done yet" in capsys.readouterr().out


def test_papers_bin_centres_fail(capsys):
    # The paper prints c_j = j / J; zipdpl places the bins at j / (J - 1).
    def encode_j_over_J(a, bins, sigma):
        c = torch.arange(bins, dtype=a.dtype) / bins
        return torch.softmax(-((c - a.unsqueeze(-1)) ** 2) / sigma, dim=-1)

    assert not check_encode(encode_j_over_J)
    out = capsys.readouterr().out
    assert "[FAIL]" in out and "j / J" in out


def test_gaussian_with_two_sigma_squared_fails(capsys):
    def encode_gauss(a, bins, sigma):
        c = torch.linspace(0, 1, bins, dtype=a.dtype)
        return torch.softmax(-((c - a.unsqueeze(-1)) ** 2) / (2 * sigma**2), dim=-1)

    assert not check_encode(encode_gauss)
    assert "2 sigma^2" in capsys.readouterr().out


def test_missing_normalisation_fails(capsys):
    def encode_unnormalised(a, bins, sigma):
        c = torch.linspace(0, 1, bins, dtype=a.dtype)
        return torch.exp(-((c - a.unsqueeze(-1)) ** 2) / sigma)

    assert not check_encode(encode_unnormalised)
    assert "sum to 1" in capsys.readouterr().out


def test_flat_input_only_fails():
    # Works on a vector but breaks batched shapes: the check must catch it, without raising.
    def encode_flat(a, bins, sigma):
        c = torch.linspace(0, 1, bins, dtype=a.dtype)
        return torch.softmax(-((c[None, :] - a.reshape(-1, 1)) ** 2) / sigma, dim=-1)

    assert not check_encode(encode_flat)


def test_unbiased_decode_fails_the_papers_decode_check(capsys):
    # The exercise is Eq. (iSMT) itself; zipdpl's unbiased decode is a different function.
    def unbiased(p):
        return SoftmaxTransform(bins=p.shape[-1], sigma=0.1).double().decode(p)

    assert not check_decode_expectation(unbiased)
    assert "[FAIL]" in capsys.readouterr().out
