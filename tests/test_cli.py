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


def test_unknown_command(capsys):
    assert main(["frobnicate"]) == 2
    assert "unknown command 'frobnicate'" in capsys.readouterr().err


def test_help_lists_the_core_then_the_research_commands(capsys):
    assert main(["--help"]) == 0
    core, research = capsys.readouterr().out.split("\nresearch")
    for command in ("bench", "collect", "train", "evaluate", "reproduce", "demo"):
        assert f"\n  {command} " in core
    for command in ("blend", "dart", "noise", "smoothing"):
        assert f"\n  {command} " in research and command not in core


@pytest.mark.parametrize("command", ["blend", "dart", "noise", "smoothing"])
def test_research_commands_dispatch(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0 and f"usage: python -m zipdpl {command}" in capsys.readouterr().out
