"""Reliability: finished work is never replaced without --overwrite, a leftover of an interrupted
write is never taken for a demo, a flag the user typed wins over the fast mode (which says what
it shrank), a bad input is refused before the expensive work with the file or argument named,
and no server listens beyond 127.0.0.1. One test (or two) per item of the reliability issue;
each fails on the code before its fix."""

import fnmatch
import io
import os
import re
import shutil
import socket
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny import TINY, tiny_checkpoint, tiny_config

import zipdpl.bench as bench_mod
import zipdpl.demo as demo_mod
import zipdpl.evaluate as evaluate_mod
import zipdpl.reproduce as reproduce_mod
import zipdpl.sim.bench as sim_bench
from zipdpl.checkpoint import SHIPPED, load_checkpoint
from zipdpl.data import find_demos, load_demo, save_demo
from zipdpl.train import config_from_args, read_log, train
from zipdpl.train import main as train_main


def _refuse(what):
    """A stand-in for expensive work that the test says must not start."""

    def refuse(*args, **kwargs):
        raise AssertionError(f"{what} started, but the input should have been refused before")

    return refuse


# ---- 1. a finished run is not replaced without --overwrite; a resume from nothing says so ------


def _tiny_train_argv(demos, out, epochs):
    sets = [f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in TINY.items()]
    argv = ["--data", str(demos), "--out", str(out), "--epochs", str(epochs), "--val", "0"]
    argv += ["--batch-size", "3", "--threads", "1", "--checkpoint-every", "1", "--window", "none"]
    return argv + [x for s in sets for x in ("--set", s)]


def test_train_refuses_to_start_afresh_over_a_run_unless_overwrite(demos, tmp_path, capsys):
    run = tmp_path / "run"
    tiny_checkpoint(demos, run, epochs=1)
    before = {f: (run / f).read_bytes() for f in ("checkpoint.pt", "log.jsonl")}
    capsys.readouterr()
    assert train_main(_tiny_train_argv(demos, run, 2)) == 2
    err = capsys.readouterr().err
    assert str(run) in err and "--resume" in err and "--overwrite" in err and "of epoch 1" in err
    assert {f: (run / f).read_bytes() for f in before} == before  # untouched
    assert train_main([*_tiny_train_argv(demos, run, 2), "--overwrite"]) == 0
    assert load_checkpoint(run / "checkpoint.pt")["epoch"] == 2
    assert [r["epoch"] for r in read_log(run / "log.jsonl")] == [0, 1]


def test_resume_without_a_checkpoint_says_it_starts_from_epoch_0(demos, tmp_path, capsys):
    (tmp_path / "log.jsonl").write_text('{"epoch": 0, "total": 1.0, "time": 9.0}\n')  # a kill
    train(tiny_config(demos, tmp_path, epochs=1), resume=True, progress_bar=False)
    assert "starts from epoch 0" in capsys.readouterr().out
    tc, _ = config_from_args(["--checkpoint-every", "3"])  # and the interval is a flag
    assert tc.checkpoint_every == 3


# ---- 2. a temporary file of an interrupted write is not a demo -------------------------------


def test_an_interrupted_demo_write_leaves_no_npz_and_leftovers_are_skipped(
    demos, tmp_path, monkeypatch, capsys
):
    folder = tmp_path / "demos"
    folder.mkdir()
    for f in sorted(demos.glob("*.npz"))[:2]:
        shutil.copy(f, folder / f.name)
    renamed = []
    monkeypatch.setattr(os, "replace", lambda src, dst: renamed.append(src))  # killed right here
    save_demo(folder / "demo_002_iii_seed2.npz", **load_demo(sorted(demos.glob("*.npz"))[2]))
    monkeypatch.undo()
    (left,) = [Path(p) for p in renamed]
    assert left.exists() and not fnmatch.fnmatch(left.name, "*.npz")
    old = folder / "demo_000_i_seed0.npz.k2j4h1x9.tmp.npz"  # an older version's leftover
    shutil.copy(sorted(folder.glob("demo_*.npz"))[0], old)
    capsys.readouterr()
    files = find_demos(folder)
    assert [f.name for f in files] == sorted(f.name for f in demos.glob("*.npz"))[:2]
    err = capsys.readouterr().err
    assert "stale temporary" in err and old.name in err and left.name in err


# ---- 3. evaluate checks where its results go before the trials run ----------------------------


def test_evaluate_refuses_an_output_it_cannot_write_before_any_trial(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(evaluate_mod, "evaluate", _refuse("a trial"))
    assert evaluate_mod.main(["--stand-still", "--json", str(tmp_path)]) == 2
    assert "--json" in (err := capsys.readouterr().err) and "is a folder" in err
    (tmp_path / "file.txt").write_text("x")
    assert evaluate_mod.main(["--stand-still", "--csv", str(tmp_path / "file.txt" / "r.csv")]) == 2
    assert "--csv" in (err := capsys.readouterr().err) and "is a file, not a folder" in err


# ---- 4. a typed flag wins over the fast mode, which says what it shrank ----------------------


def _capture(module, name, monkeypatch):
    """Replace ``module.name`` by a stand-in that keeps its arguments and stops the command."""
    seen = {}

    def stand_in(*args, **kwargs):
        seen.update(args=args, **kwargs)
        raise ValueError("stopped by the test")

    monkeypatch.setattr(module, name, stand_in)
    return seen


def test_fast_mode_says_what_it_shrank_and_a_typed_flag_wins(monkeypatch, capsys):
    monkeypatch.setenv("ZIPDPL_FAST", "1")
    seen = _capture(evaluate_mod, "evaluate", monkeypatch)
    evaluate_mod.main(["--stand-still"])
    out = capsys.readouterr().out
    assert (seen["trials"], seen["max_ticks"]) == (2, 20)
    assert "2 trials per bag state (--trials wins)" in out and "20 ticks (--max-ticks wins)" in out
    evaluate_mod.main(["--stand-still", "--trials", "30", "--max-ticks", "200"])
    assert (seen["trials"], seen["max_ticks"]) == (30, 200)
    assert "fast mode" not in capsys.readouterr().out

    seen = _capture(demo_mod, "demo", monkeypatch)
    demo_mod.main([])
    assert seen["args"][3] == 20 and "20 ticks (--max-ticks wins)" in capsys.readouterr().out
    demo_mod.main(["--max-ticks", "50"])
    assert seen["args"][3] == 50

    seen = _capture(reproduce_mod, "reproduce", monkeypatch)
    reproduce_mod.main(["--seeds", "0"])
    assert seen["args"][2] == "fast" and "(--setting wins)" in capsys.readouterr().out
    reproduce_mod.main(["--seeds", "0", "--setting", "class"])
    assert seen["args"][2] == "class"

    tc, _ = config_from_args([])  # train: fixed before, kept
    assert tc.epochs == 2 and "2 epochs (--epochs wins)" in capsys.readouterr().out
    assert config_from_args(["--epochs", "300"])[0].epochs == 300


# ---- 5. zero ticks or episodes are refused, before any work -----------------------------------


def test_zero_ticks_and_zero_episodes_are_refused_before_any_work(tmp_path, monkeypatch, capsys):
    import zipdpl.sim

    with pytest.raises(ValueError, match="max_ticks: expected None or an integer >= 1"):
        evaluate_mod.evaluate(tmp_path / "not-read-yet.pt", max_ticks=0)
    monkeypatch.setattr(zipdpl.sim, "UnzipEnv", _refuse("the simulator"))
    assert evaluate_mod.main(["--stand-still", "--max-ticks", "0"]) == 2
    assert "max_ticks" in capsys.readouterr().err
    monkeypatch.setattr(sim_bench, "UnzipEnv", _refuse("the simulator"))
    with pytest.raises(SystemExit) as e:
        sim_bench.main(["--episodes", "0"])
    assert e.value.code == 2 and "--episodes: expected an integer >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="episodes"):
        sim_bench.bench(episodes=0)


# ---- 6. a wrong value is refused, not read as another -----------------------------------------


def demo_with(demos, path, **fields):
    """A copy of the first demo at ``path`` with ``fields`` replaced, written by numpy itself (not
    by save_demo, which would refuse the bad values)."""
    with np.load(sorted(demos.glob("*.npz"))[0]) as z:
        np.savez(path, **{**{k: z[k] for k in z.files}, **fields})
    return path


def test_a_demo_whose_success_is_a_string_is_refused(demos, tmp_path):
    path = demo_with(demos, tmp_path / "bad.npz", success=np.array("False"))
    with pytest.raises(ValueError, match=r"bad\.npz: field 'success' should be a bool"):
        load_demo(path)


def test_a_checkpoint_labelled_a_with_the_config_of_d_is_refused(tmp_path):
    ck = load_checkpoint(SHIPPED)
    ck["variant"] = "A"
    torch.save(ck, tmp_path / "A.pt")
    with pytest.raises(ValueError, match=r"A\.pt: labelled variant A, but its config has use_smt"):
        load_checkpoint(tmp_path / "A.pt")


# ---- 7. a complex action is refused -----------------------------------------------------------


def test_a_complex_action_is_refused(env):
    obs, _ = env.reset(seed=0, options={"bag_state": "i"})
    with pytest.raises(ValueError, match="action: expected real numbers.*complex"):
        env.step(obs["joints"] + 0.1j)
    with pytest.raises(ValueError, match="action: expected real numbers.*bool"):
        env.step(np.ones(8, bool))


# ---- 8. reproduce and bench refuse their flags before minutes of work -------------------------


def test_reproduce_checks_seeds_and_workers_before_collecting(tmp_path, monkeypatch, capsys):
    import zipdpl.sim.collect

    monkeypatch.setattr(zipdpl.sim.collect, "collect", _refuse("collecting the demos"))
    monkeypatch.setattr(reproduce_mod, "experiment", _refuse("training"))
    missing = str(tmp_path / "MISSING")
    kw = dict(data=missing, out=str(tmp_path / "out"), rows_dir=None, doc=None, chart=None)
    with pytest.raises(ValueError, match=r"seeds: expected an integer >= 0 .*got -1"):
        reproduce_mod.reproduce("D", [-1], "fast", **kw)
    with pytest.raises(ValueError, match="workers: expected an integer >= 1"):
        reproduce_mod.reproduce("D", [0], "fast", workers=0, **kw)
    assert reproduce_mod.main(["--models", "D", "--seeds", "-1", "--data", missing]) == 2
    assert "seeds" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, named",
    [
        (["eval", "--trials", "0"], "--trials"),
        (["policy", "--checkpoint", "TEXT"], "text.pt"),
        (["model", "--repeats", "0"], "--repeats"),
        (["--trials", "0"], "--trials"),
    ],
)
def test_bench_refuses_its_flags_before_any_benchmark(argv, named, tmp_path, monkeypatch, capsys):
    for name in ("bench_eval", "bench_policy", "bench_model"):
        monkeypatch.setattr(bench_mod, name, _refuse(name))
    monkeypatch.setattr(sim_bench, "bench", _refuse("bench sim"))
    text = tmp_path / "text.pt"
    text.write_text("hello\n")
    with pytest.raises(SystemExit) as e:
        bench_mod.main([str(text) if a == "TEXT" else a for a in argv])
    assert e.value.code == 2 and named in capsys.readouterr().err


# ---- 9. a checkpoint is checked when it is read, naming the file ------------------------------


class _Thing:
    pass


def test_checkpoint_faults_are_refused_when_read_naming_the_file(tmp_path):
    text = tmp_path / "text.pt"
    text.write_text("epoch 10, loss 0.1\n")
    with pytest.raises(ValueError, match=r"text\.pt: .*not the zip archive that torch\.save"):
        load_checkpoint(text)
    good = load_checkpoint(SHIPPED)
    nan_weights = {k: v * float("nan") for k, v in good["model"].items()}
    cases = {
        "offset7": ({"command_offset": torch.zeros(7)}, "'command_offset' should be 8 finite"),
        "offset_nan": ({"command_offset": torch.full((8,), float("nan"))}, ".*with NaN"),
        "list": ({"model": [1, 2]}, "'model' should be a state dict"),
        "nan": ({"model": nan_weights}, "weights '.*' contain NaN"),
    }
    for name, (change, message) in cases.items():
        torch.save({**good, **change}, tmp_path / f"{name}.pt")
        with pytest.raises(ValueError, match=f"{name}\\.pt: {message}"):
            load_checkpoint(tmp_path / f"{name}.pt")
    torch.save({**good, "extra": _Thing()}, tmp_path / "pickle.pt")
    with pytest.raises(ValueError, match=r"pickle\.pt: .*Python objects") as e:
        load_checkpoint(tmp_path / "pickle.pt")
    assert "weights_only=False" not in str(e.value) and "likely succeed" not in str(e.value)


# ---- 10. malformed demos and reset options: refused with the file or argument named -----------


def test_a_demo_header_claiming_terabytes_is_refused_before_any_allocation(demos, tmp_path):
    src = sorted(demos.glob("*.npz"))[0]
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "image.npy":
                head = io.BytesIO()
                header = {"descr": "|u1", "fortran_order": False, "shape": (10**9, 64, 64, 3)}
                np.lib.format.write_array_header_1_0(head, header)
                data = head.getvalue() + b"\0" * 64
            zout.writestr(name, data)
    with pytest.raises(ValueError, match=r"huge\.npz: field 'image' claims shape \(1000000000"):
        load_demo(path)


def test_a_demo_seed_that_is_text_is_refused_naming_the_file(demos, tmp_path):
    path = demo_with(demos, tmp_path / "seed.npz", seed=np.array("abc"))
    with pytest.raises(ValueError, match=r"seed\.npz: field 'seed' should be an integer"):
        load_demo(path)


def test_reset_options_that_are_not_a_dict_are_refused(env):
    with pytest.raises(ValueError, match=r"options: expected a dict .*got list \['i'\]"):
        env.reset(seed=0, options=["i"])


# ---- 11. no server beyond 127.0.0.1, and none for a static file -------------------------------


def test_a_recording_starts_no_server(env, tmp_path, monkeypatch):
    from meshcat_html import commands

    from zipdpl.sim.expert import ScriptedExpert
    from zipdpl.sim.rollout import run_episode
    from zipdpl.sim.viewer import HtmlRecorder

    monkeypatch.setattr(subprocess, "Popen", _refuse("a server process"))
    rec = HtmlRecorder(env, every=5)
    run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=5, on_tick=rec.on_tick)
    path = rec.save(tmp_path / "t.html")
    rec.close()
    kinds = [c["type"] for c in commands(path)]
    assert kinds.count("set_animation") == 1 and "set_object" in kinds


def _listening(pid: int) -> list[str]:
    """The addresses that process ``pid`` listens on (TCP, from /proc/net/tcp and tcp6)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            found = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            continue
        if found:
            inodes.add(found.group(1))
    out = []
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] != "0A" or cols[9] not in inodes:  # 0A: LISTEN
                continue
            raw = bytes.fromhex(cols[1].split(":")[0])
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))  # host order
            out.append(socket.inet_ntop(family, raw))
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc/net/tcp")
def test_the_live_viewer_listens_on_127_0_0_1_only(env):
    from zipdpl.sim.viewer import MeshcatViewer

    viewer = MeshcatViewer(env)
    try:
        addresses = _listening(viewer.vis.window.server_proc.pid)
        assert viewer.vis.url().startswith("http://127.0.0.1:")
    finally:
        viewer.close()
    assert len(addresses) >= 2 and set(addresses) == {"127.0.0.1"}  # web and ZeroMQ
