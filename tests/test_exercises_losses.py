"""Notebook 04's exercise: the solution passes its check, and plausible wrong answers fail it."""

from solutions import losses as solutions

from zipdpl.exercises.losses import check_alpha_schedule
from zipdpl.losses import AlphaSchedule


def test_solution_passes(capsys):
    assert check_alpha_schedule(solutions.my_alpha)
    assert "[PASS]" in capsys.readouterr().out


def test_smooth_ramp_fails(capsys):
    # A continuous log ramp instead of steps agrees at 0 and from 1000 on, but not between.
    def wrong(epoch):
        return 0.1 if epoch >= 1000 else 1e-4 * 1000 ** (epoch / 1000)

    assert not check_alpha_schedule(wrong)
    assert "epoch 1:" in capsys.readouterr().out


def test_linear_steps_fail(capsys):
    # Equal steps in alpha itself (not on a log scale).
    def wrong(epoch):
        return 0.1 if epoch >= 1000 else 1e-4 + (0.1 - 1e-4) * (epoch // 100) / 10

    assert not check_alpha_schedule(wrong)
    assert "epoch 100:" in capsys.readouterr().out


def test_counting_batches_fails(capsys):
    # The pitfall: a schedule advanced per batch (4 calls per epoch) ends 4x too early.
    def wrong(epoch):
        return AlphaSchedule()(4 * epoch)

    assert not check_alpha_schedule(wrong)
    assert "[FAIL]" in capsys.readouterr().out


def test_stub_is_not_done_yet(capsys):
    def stub(epoch):
        raise NotImplementedError

    assert not check_alpha_schedule(stub)
    assert "not done yet" in capsys.readouterr().out
