"""The train command's flags come from TrainConfig: one default and one help text per setting,
and a flag the user typed wins over --full and over the fast mode; the research commands are the
train command with a study's hooks."""

import dataclasses

import pytest
from tiny import TINY

from zipdpl.checkpoint import load_checkpoint
from zipdpl.cli import field_docs
from zipdpl.model import ModelConfig
from zipdpl.train import TrainConfig
from zipdpl.train_cli import FAST_EPOCHS, FULL, FULL_MODEL, config_from_args, parser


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
    assert tc.average_epochs == 0  # the last weights, as the paper keeps them
    # the model's part: the paper's model D, by hand
    paper = {
        "joint_output": "angle",
        "num_points": 4,
        "map_grid": 0,
        "tactile_output": "reading",
        "tactile_reading_head": False,
        "tactile_step_detached": False,
        "points_step_head": False,
        "image_step_head": False,
    }
    named = {k: v for k, v in paper.items() if "_step_head" not in k}  # the heads: not named
    assert FULL_MODEL == paper and tc.overrides == FULL_MODEL
    assert tc.model_config() == ModelConfig(**paper)
    assert tc.name() == "D" + "".join(f"+{k}={v}" for k, v in sorted(named.items()))
    tc, _ = config_from_args(["--full", "--joint-loss", "per_joint", "--epochs", "5"])
    assert (tc.joint_loss, tc.epochs, tc.alpha_end_epoch) == ("per_joint", 5, 1000)
    tc, _ = config_from_args(["--full", "--set", "joint_output=step", "--set", "num_points=8"])
    assert tc.overrides == {**paper, "joint_output": "step", "num_points": 8}
    assert tc.name() == "D" + "".join(
        f"+{k}={v}" for k, v in sorted(named.items()) if k not in ("joint_output", "num_points")
    )
    # without --full: the recipe's model
    assert config_from_args([])[0].model_config() == ModelConfig()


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
        (["--joint-loss", "mse"], "--joint-loss: expected"),
    ],
)
def test_bad_flags_are_refused_before_any_work(argv, what, capsys, monkeypatch):
    monkeypatch.delenv("ZIPDPL_FAST", raising=False)
    with pytest.raises(SystemExit) as e:
        config_from_args(argv)
    assert e.value.code == 2 and what in capsys.readouterr().err


def _tiny_argv(demos, out, epochs=1):
    sets = [f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in TINY.items()]
    argv = ["--data", str(demos), "--out", str(out), "--epochs", str(epochs), "--val", "0"]
    argv += ["--batch-size", "3", "--threads", "1", "--window", "5"]
    return argv + [x for s in sets for x in ("--set", s)]


@pytest.mark.parametrize(
    "command, flags, recorded",
    [
        ("train", [], {}),
        ("burn-in", [], {"burn_in": True}),
        ("feedback", ["--feedback", "0.5"], {"feedback": 0.5}),
        ("cosine-lr", [], {"lr_schedule": "cosine"}),
        ("warmup-lr", ["--warmup-epochs", "1"], {"lr_schedule": "warmup", "warmup_epochs": 1}),
        (
            "step-lr",
            ["--decay-epoch", "1", "--factor", "0.5", "--epochs", "2"],
            {"lr_schedule": "step", "decay_epoch": 1, "decay_factor": 0.5},
        ),
        ("state-weight", ["--weight", "iii=2"], {"state_weights": "iii=2"}),
        (
            "part-lr",
            ["--modules", "tactile_head", "--scale", "2"],
            {"part_lr_modules": "tactile_head", "part_lr_scale": 2.0},
        ),
    ],
)
def test_the_research_commands_train_with_their_hooks(demos, tmp_path, command, flags, recorded):
    """``python -m zipdpl COMMAND`` + train flags: the run's checkpoint records the study's
    settings (and the plain train command none of them); the train flags reach the run."""
    from zipdpl.__main__ import main

    run = tmp_path / command
    epochs = int(flags[flags.index("--epochs") + 1]) if "--epochs" in flags else 1
    assert main([command, *flags, *_tiny_argv(demos, run, epochs)]) == 0
    saved = load_checkpoint(run / "checkpoint.pt")["train_config"]
    assert {k: saved[k] for k in recorded} == recorded
    studies = {"burn_in", "feedback", "lr_schedule", "warmup_epochs", "state_weights"}
    studies |= {"decay_epoch", "decay_factor", "part_lr_modules", "part_lr_scale"}
    assert not studies - set(recorded) & set(saved)
    assert (saved["epochs"], saved["window"], saved["overrides"]["hidden"]) == (epochs, 5, 16)


def test_an_unknown_set_field_is_refused_naming_the_model_fields():
    from zipdpl.train_cli import parse_settings

    with pytest.raises(ValueError, match=r"--set hiden=64: 'hiden' is not a setting.*hidden"):
        parse_settings(["hiden=64"])
    assert parse_settings(["hidden=64", "conv_channels=16,32"]) == {
        "hidden": 64,
        "conv_channels": (16, 32),
    }
