"""The command line at tiny sizes (the benchmark's figures themselves come from `make bench`)."""

import json

import pytest

from zipdpl.__main__ import main


def test_bench_model_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "bench.json"
    args = ["bench", "model", "--sequences", "2", "--steps", "12", "--batch", "2", "--repeats", "1"]
    assert main([*args, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "training epoch, sequence forward" in text and "closed-loop step" in text
    r = json.loads(out.read_text())
    assert r["epoch_s"] > 0 and r["epoch_stepwise_s"] > 0 and r["step_ms"] > 0
    assert set(r["parameters"]) == set("ABCDE")


def test_bench_times_the_trainers_own_update_in_the_recipes_windows(monkeypatch):
    """``bench model``'s epoch is the recipe's: every batch through ``zipdpl.train.update``, in
    windows of ``TrainConfig.window`` ticks, on the model ``TrainConfig`` builds, with its
    loss weight."""
    import zipdpl.train
    from zipdpl.bench import time_epoch

    seen, real = [], zipdpl.train.update

    def spy(model, opt, batch, alpha, joints_weight=1.0, forward=None):
        seen.append((model.cfg, tuple(batch.inputs["image"].shape[:2]), joints_weight, forward))
        return real(model, opt, batch, alpha, joints_weight, forward)

    monkeypatch.setattr(zipdpl.train, "update", spy)
    tc = zipdpl.train.TrainConfig()
    time_epoch("D", sequences=3, steps=2 * tc.window, batch=4)
    # 3 sequences of 2 windows each: 6 windows, in batches of 4 and 2
    assert [s[1] for s in seen] == [(4, tc.window), (2, tc.window)]
    assert all(s[0] == tc.model_config() and s[2] == tc.joints_weight() for s in seen)
    assert all(s[3] is None for s in seen)  # the trainer's default forward: teacher forcing
    seen.clear()
    time_epoch("D", sequences=1, steps=12, batch=2, stepwise=True)  # shorter than a window
    assert [s[1] for s in seen] == [(1, 12)] and seen[0][3] is not None


def test_unknown_command(capsys):
    assert main(["frobnicate"]) == 2
    assert "unknown command 'frobnicate'" in capsys.readouterr().err


def test_help_lists_the_core_then_the_research_commands(capsys):
    assert main(["--help"]) == 0
    core, research = capsys.readouterr().out.split("\nresearch")
    for command in ("bench", "collect", "train", "evaluate", "reproduce", "demo"):
        assert f"\n  {command} " in core
    for command in ("blend", "dart", "noise", "smoothing", "burn-in", "feedback", "cosine-lr"):
        assert f"\n  {command} " in research and command not in core


@pytest.mark.parametrize(
    "command", ["blend", "dart", "noise", "smoothing", "burn-in", "feedback", "cosine-lr"]
)
def test_research_commands_dispatch(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0 and f"usage: python -m zipdpl {command}" in capsys.readouterr().out
