"""Notebook 03's exercise: the solution passes its check, and plausible wrong answers fail it."""

from solutions import tactile as solutions

from zipdpl.exercises.tactile import check_to_channels


def test_solution_passes(capsys):
    assert check_to_channels(solutions.my_to_channels)
    assert "[PASS]" in capsys.readouterr().out


def test_plain_reshape_fails(capsys):
    # Reshaping without moving the axis mixes taxels and axes into the channels.
    def wrong(r):
        return r.reshape(*r.shape[:-4], 6, 4, 4)

    assert not check_to_channels(wrong)
    out = capsys.readouterr().out
    assert "[FAIL]" in out and "channel 0, row 0, column 1" in out


def test_axis_major_order_fails(capsys):
    # channel = axis * 2 + finger (axes outermost) is the other plausible order.
    def wrong(r):
        x = r.movedim(-1, -4)  # (..., axis, finger, row, col)
        return x.reshape(*r.shape[:-4], 6, 4, 4)

    assert not check_to_channels(wrong)
    assert "channel 1" in capsys.readouterr().out


def test_dropping_the_batch_fails(capsys):
    def wrong(r):
        return r.movedim(-1, -3).reshape(6, 4, 4) if r.dim() == 4 else r[..., 0, 0, 0, 0]

    assert not check_to_channels(wrong)
    assert "expected shape" in capsys.readouterr().out


def test_stub_is_not_done_yet(capsys):
    def stub(r):
        raise NotImplementedError

    assert not check_to_channels(stub)
    assert "not done yet" in capsys.readouterr().out
