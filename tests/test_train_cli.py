"""The train command's flags come from TrainConfig: one default and one help text per setting,
and a flag the user typed wins over --full and over the fast mode."""

import dataclasses

import pytest

from zipdpl.cli import field_docs
from zipdpl.train import FAST_EPOCHS, FULL, TrainConfig, config_from_args, parser


def test_every_field_is_a_flag_with_its_docstring_as_help():
    docs = field_docs(TrainConfig)
    actions = {a.dest: a for a in parser()._actions}
    for f in dataclasses.fields(TrainConfig):
        if f.name == "overrides":  # --set FIELD=VALUE
            continue
        assert f.name in actions, f.name
        assert docs[f.name] and actions[f.name].help.startswith(docs[f.name].replace("%", "%%"))
    assert "--val" in actions["val_demos"].option_strings  # the short name the docs use


def test_no_flags_give_the_dataclass_defaults(monkeypatch):
    monkeypatch.delenv("ZIPDPL_FAST", raising=False)
    tc, _ = config_from_args([])
    assert tc == TrainConfig(out="out/train/D")
    tc, _ = config_from_args(["--variant", "B"])
    assert tc.out == "out/train/B"


def test_flags_are_parsed_to_the_fields_types(monkeypatch):
    monkeypatch.delenv("ZIPDPL_FAST", raising=False)
    argv = "--epochs 7 --lr 3e-3 --window 50 --betas 0.8,0.99 --val 0 --alpha-end-epoch none"
    tc, _ = config_from_args([*argv.split(), "--set", "num_points=8", "--set", "hidden=32"])
    assert (tc.epochs, tc.lr, tc.window, tc.betas, tc.val_demos) == (7, 3e-3, 50, (0.8, 0.99), 0)
    assert tc.alpha_end_epoch is None and tc.overrides == {"num_points": 8, "hidden": 32}
    tc, _ = config_from_args(["--window", "None"])
    assert tc.window is None


def test_full_sets_the_papers_setting_and_typed_flags_win(monkeypatch):
    monkeypatch.delenv("ZIPDPL_FAST", raising=False)
    tc, _ = config_from_args(["--full"])
    assert {k: getattr(tc, k) for k in FULL} == FULL
    tc, _ = config_from_args(["--full", "--joint-loss", "per_joint", "--epochs", "5"])
    assert (tc.joint_loss, tc.epochs, tc.alpha_end_epoch) == ("per_joint", 5, 1000)


def test_fast_mode_shrinks_only_what_was_not_typed(monkeypatch, capsys):
    monkeypatch.setenv("ZIPDPL_FAST", "1")
    tc, _ = config_from_args([])
    assert tc.epochs == FAST_EPOCHS and "fast mode" in capsys.readouterr().out
    tc, _ = config_from_args(["--epochs", "300"])
    assert tc.epochs == 300


@pytest.mark.parametrize(
    "argv, what",
    [
        (["--epochs", "0"], "epochs"),
        (["--lr", "2"], "lr"),
        (["--variant", "Z"], "Z"),
        (["--set", "num_points"], "FIELD=VALUE"),
        (["--epochs", "many"], "epochs"),
        (["--joint-loss", "mse"], "joint_loss"),
    ],
)
def test_bad_flags_are_refused_before_any_work(argv, what, capsys, monkeypatch):
    monkeypatch.delenv("ZIPDPL_FAST", raising=False)
    with pytest.raises(SystemExit) as e:
        config_from_args(argv)
    assert e.value.code == 2 and what in capsys.readouterr().err
