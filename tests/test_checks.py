"""The shared input checks (zipdpl/checks.py): what passes, what is refused, and the message."""

import pytest

from zipdpl.checks import check_int, check_number


@pytest.mark.parametrize("v", [0, 0.5, 0.999])
def test_number_in_a_half_open_interval_passes(v):
    assert check_number("x", v, 0, 1) == float(v)


@pytest.mark.parametrize("v", [1, -0.1, float("nan"), float("inf"), True, "0.5", None])
def test_number_outside_or_not_a_number_is_refused(v):
    with pytest.raises(ValueError, match=r"^x: expected a number in \[0, 1\), got "):
        check_number("x", v, 0, 1)


def test_number_messages_name_the_interval_and_the_quantity():
    with pytest.raises(ValueError, match=r"lr: expected a number in \(0, 1\), got 0$"):
        check_number("lr", 0, 0, 1, lo_open=True)
    with pytest.raises(ValueError, match=r"f: expected a number in \[0, 1\], got 1.5$"):
        check_number("f", 1.5, 0, 1, hi_open=False)
    assert check_number("f", 1, 0, 1, hi_open=False) == 1.0
    with pytest.raises(ValueError, match="noise: expected a std in rad, a number >= 0, got -1"):
        check_number("noise", -1, 0, what="a std in rad")


@pytest.mark.parametrize("v, ok", [(1, True), (5, True), (0, False), (True, False), (1.0, False)])
def test_int(v, ok):
    if ok:
        assert check_int("n", v) == v
    else:
        with pytest.raises(ValueError, match=r"n: expected an integer >= 1, got "):
            check_int("n", v)


def test_int_or_none_with_a_unit():
    assert check_int("window", None, 2, none=True) is None
    with pytest.raises(ValueError, match="window: expected None or an integer >= 2 ticks, got 1"):
        check_int("window", 1, 2, none=True, what="ticks")
