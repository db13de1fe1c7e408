"""The fast mode's rule for command-line values: a typed value wins; the fast mode says what
it set."""

from zipdpl.fastmode import flag_or_pick


def test_a_typed_value_wins_in_either_mode(monkeypatch, capsys):
    for env in ("1", ""):
        monkeypatch.setenv("ZIPDPL_FAST", env)
        assert flag_or_pick(300, 30, 2, "--trials", "{} trials") == 300
    assert capsys.readouterr().out == ""


def test_without_a_typed_value_the_mode_picks(monkeypatch, capsys):
    monkeypatch.setenv("ZIPDPL_FAST", "")
    assert flag_or_pick(None, 30, 2, "--trials", "{} trials") == 30
    assert capsys.readouterr().out == ""  # a learner's run says nothing
    monkeypatch.setenv("ZIPDPL_FAST", "1")
    assert flag_or_pick(None, 30, 2, "--trials", "{} trials") == 2
    assert capsys.readouterr().out == "fast mode (ZIPDPL_FAST): 2 trials (--trials wins)\n"
