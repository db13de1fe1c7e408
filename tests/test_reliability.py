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
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny import SAMPLE, TINY, tiny_checkpoint, tiny_config

import zipdpl.bench as bench_mod
import zipdpl.demo as demo_mod
import zipdpl.evaluate as evaluate_mod
import zipdpl.reproduce as reproduce_mod
import zipdpl.sim.bench as sim_bench
from zipdpl.checkpoint import SHIPPED, load_checkpoint
from zipdpl.data import find_demos, load_demo, save_demo
from zipdpl.train import read_log, train
from zipdpl.train_cli import config_from_args
from zipdpl.train_cli import main as train_main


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
    assert "--max-ticks: expected" in capsys.readouterr().err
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
    monkeypatch.setattr(reproduce_mod, "train_and_evaluate", _refuse("training"))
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
        (["train", "--device", "gpu"], "--device: expected 'auto', 'cpu' or 'cuda'"),
        (["model", "--device", "cuda"], "--device: only bench train"),
        (["model", "--checkpoint", "TEXT"], "--checkpoint: bench policy and bench eval run"),
        (["train", "--checkpoint", "TEXT"], "--checkpoint: bench policy and bench eval run"),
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
        "conv": (
            {"config": {**good["config"], "conv_channels": 5}},
            r"its model 'config' cannot be built \(conv_channels: expected two ints, got 5\)",
        ),
        "bins": (
            {"config": {**good["config"], "bins": 0}},
            "its model 'config' cannot be built .*bins",
        ),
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


# ---- 12. a checkpoint's bytes and dtypes are checked on load; bad weights name the file --------


def _flip_tensor_bytes(path: Path, n: int = 64):
    """Invert ``n`` bytes in the middle of the largest tensor stored in the checkpoint ``path``
    (its zip member, found from its local header): a damaged disk or download."""
    import struct

    with zipfile.ZipFile(path) as z:
        info = max(z.infolist(), key=lambda i: i.file_size)
    raw = bytearray(path.read_bytes())
    at = info.header_offset
    name_len, extra_len = struct.unpack("<HH", raw[at + 26 : at + 30])
    start = at + 30 + name_len + extra_len + info.file_size // 2
    raw[start : start + n] = bytes(b ^ 0xFF for b in raw[start : start + n])
    path.write_bytes(bytes(raw))
    return info.filename


def test_a_checkpoint_with_flipped_bytes_is_refused_and_the_committed_ones_load(tmp_path):
    bad = tmp_path / "flipped.pt"
    shutil.copy(SHIPPED, bad)
    member = _flip_tensor_bytes(bad)
    with pytest.raises(ValueError, match=r"flipped\.pt: corrupted: .*CRC") as e:
        load_checkpoint(bad)
    assert member in str(e.value)
    for path in sorted(SHIPPED.parent.glob("*.pt")):  # committed before the check: unchanged
        assert load_checkpoint(path)["format"] == "zipdpl-checkpoint"


def test_a_checkpoint_with_integer_weights_is_refused_naming_the_key(tmp_path):
    ck = load_checkpoint(SHIPPED)
    key = next(iter(ck["model"]))
    ck["model"][key] = ck["model"][key].long()
    torch.save(ck, tmp_path / "int64.pt")
    with pytest.raises(ValueError, match=rf"int64\.pt: weights '{re.escape(key)}' .*torch\.int64"):
        load_checkpoint(tmp_path / "int64.pt")


def test_weights_that_overflow_are_refused_on_load_naming_the_checkpoint(tmp_path):
    from zipdpl.policy import Policy

    ck = load_checkpoint(SHIPPED)
    ck["model"] = {k: v * 1e30 for k, v in ck["model"].items()}  # finite, but absurd
    torch.save(ck, tmp_path / "huge.pt")
    with pytest.raises(ValueError, match=r"huge\.pt: .*NaN or inf"):
        Policy.from_checkpoint(tmp_path / "huge.pt")


# ---- 13. evaluate: outputs that are inputs, duplicate states, orphaned workers, other scenes ----


def test_evaluate_refuses_an_output_that_is_its_input_or_another_output(tmp_path, capsys):
    ckpt = tmp_path / "m.pt"
    shutil.copy(SHIPPED, ckpt)
    before = ckpt.read_bytes()
    for argv, named in (
        (["--checkpoint", str(ckpt), "--json", str(ckpt)], "--json"),
        (["--checkpoint", str(ckpt), "--csv", str(tmp_path / "." / "m.pt")], "--csv"),
        (["--stand-still", "--json", str(tmp_path / "r"), "--csv", str(tmp_path / "r")], "--csv"),
    ):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(evaluate_mod, "evaluate", _refuse("a trial"))
            assert evaluate_mod.main(argv) == 2
        err = capsys.readouterr().err
        assert named in err and ("--checkpoint" in err or "--json" in err), err
    assert ckpt.read_bytes() == before


def test_evaluate_refuses_duplicate_states_before_any_trial(monkeypatch):
    import zipdpl.sim
    from zipdpl.sim.expert import StandStill

    monkeypatch.setattr(zipdpl.sim, "UnzipEnv", _refuse("the simulator"))
    with pytest.raises(ValueError, match=r"states: .*'i' twice"):
        evaluate_mod.evaluate(StandStill(), trials=1, states=["i", "i"], progress_bar=False)


def _gone(pid: int, within: float) -> bool:
    """True once process ``pid`` has ended (or is a zombie, ended but not reaped) within
    ``within`` seconds."""
    import time

    end = time.time() + within
    while time.time() < end:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.1)
    return False


_SLOW_EVALUATION = '''
import os, sys, time
from pathlib import Path
from zipdpl.evaluate import evaluate
from zipdpl.sim.expert import StandStill

class Slow(StandStill):
    """Stands still, slowly (a trial outlasts the test); says which worker is in a trial."""
    def act(self, obs):
        (Path(sys.argv[1]) / str(os.getpid())).touch()
        time.sleep(0.5)
        return super().act(obs)

if __name__ == "__main__":
    evaluate(Slow(), trials=4, states=["i"], workers=2, progress_bar=False)
'''


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads Linux's /proc")
def test_evaluate_workers_end_with_their_parent(tmp_path):
    import signal
    import time

    script, marks = tmp_path / "slow_evaluation.py", tmp_path / "in_a_trial"
    script.write_text(_SLOW_EVALUATION)
    marks.mkdir()
    parent = subprocess.Popen(
        [sys.executable, str(script), str(marks)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    workers = []
    try:
        end = time.time() + 120  # spawning imports torch and MuJoCo in each worker
        while len(workers) < 2 and time.time() < end and parent.poll() is None:
            time.sleep(0.1)
            workers = [int(p.name) for p in marks.iterdir()]
        assert len(workers) == 2, parent.communicate(timeout=5)[1].decode()
        parent.kill()  # kill -9, in the middle of the workers' trials: no chance to stop its pool
        parent.wait()
        assert all(_gone(pid, 5.0) for pid in workers), "workers outlived their parent"
    finally:
        for pid in workers:
            if not _gone(pid, 0):
                os.kill(pid, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()
        parent.communicate()


def test_evaluate_refuses_a_checkpoint_of_another_scene_unless_allowed(tmp_path, monkeypatch):
    from zipdpl.sim.env import SCENE_VERSION

    ck = load_checkpoint(SHIPPED)
    ck["scene_version"] = "1"
    torch.save(ck, tmp_path / "old.pt")
    want = (
        rf"old\.pt: trained on demos of scene version '1'.* '{SCENE_VERSION}'.*--allow-other-scene"
    )
    with pytest.raises(ValueError, match=want):
        evaluate_mod.evaluate(tmp_path / "old.pt", trials=1, states=["i"], max_ticks=1)
    res = evaluate_mod.evaluate(
        tmp_path / "old.pt",
        trials=1,
        states=["i"],
        max_ticks=1,
        allow_other_scene=True,
        progress_bar=False,
    )
    assert res["trained_scene_version"] == "1" and res["allow_other_scene"] is True
    seen = _capture(evaluate_mod, "evaluate", monkeypatch)
    evaluate_mod.main(["--checkpoint", str(tmp_path / "old.pt"), "--allow-other-scene"])
    assert seen["allow_other_scene"] is True


# ---- 14. demos: another scene, failed, beyond the joints' range, one tick ------------------------


def _copies(demos, folder, **fields):
    """Copies of the tiny demos in ``folder``, with ``fields`` replaced in each (numpy's own
    writer, not save_demo)."""
    folder.mkdir()
    for f in sorted(demos.glob("*.npz")):
        with np.load(f) as z:
            np.savez(folder / f.name, **{**{k: z[k] for k in z.files}, **fields})
    return sorted(folder.glob("*.npz"))


def test_demos_of_another_scene_are_refused_unless_allowed(demos, tmp_path):
    from zipdpl.data import DemoDataset
    from zipdpl.sim.env import SCENE_VERSION

    old = _copies(demos, tmp_path / "old", scene_version=np.array("1"))
    want = rf"{re.escape(old[0].name)}: .*scene version '{SCENE_VERSION}'.*'1'.*allow_other_scene"
    with pytest.raises(ValueError, match=want):
        DemoDataset(old)
    assert DemoDataset(old, allow_other_scene=True).scene_version == "1"
    mixed = [*old[:2], *sorted(demos.glob("*.npz"))[2:]]
    with pytest.raises(ValueError, match="scene version"):
        DemoDataset(mixed, allow_other_scene=True)  # mixed versions: never
    assert len(DemoDataset(find_demos(SAMPLE))) == 12  # the committed demos: still trainable


def test_a_failed_demo_or_one_beyond_the_joint_range_is_refused_naming_the_file(demos, tmp_path):
    from zipdpl.data import DemoDataset

    good = sorted(demos.glob("*.npz"))
    failed = demo_with(demos, tmp_path / "failed.npz", success=np.array(False))
    with pytest.raises(ValueError, match=r"failed\.npz: .*success False"):
        DemoDataset([failed, *good[1:]])
    joints = load_demo(good[0])["joints"].copy()
    joints[5, 1] = 1e6
    wild = demo_with(demos, tmp_path / "wild.npz", joints=joints)
    with pytest.raises(ValueError, match=r"wild\.npz: field 'joints' holds 1e\+06 for joint2"):
        DemoDataset([wild, *good[1:]])


def test_the_joint_range_is_the_simulators(env):
    from zipdpl.data import JOINT_RANGE

    lo, hi = JOINT_RANGE
    np.testing.assert_allclose(lo, env.action_space.low, atol=1e-4)
    np.testing.assert_allclose(hi, env.action_space.high, atol=1e-4)


def test_demos_of_one_tick_are_refused_naming_the_file(demos, tmp_path):
    from zipdpl.data import DemoDataset

    folder = tmp_path / "short"
    folder.mkdir()
    for f in sorted(demos.glob("*.npz"))[:3]:
        d = load_demo(f)
        for k in ("image", "tactile", "joints", "action", "load", "progress"):
            d[k] = d[k][:1]
        save_demo(folder / f.name, **d)
    first = sorted(folder.glob("*.npz"))[0].name
    with pytest.raises(ValueError, match=rf"{re.escape(first)}: .*1 tick.* at least 2"):
        DemoDataset(find_demos(folder))


# ---- 15. the policy refuses observations that are not finite ------------------------------------


def test_the_policy_refuses_an_infinite_observation_naming_the_key(env):
    from zipdpl.policy import Policy

    policy = Policy.from_checkpoint(SHIPPED)
    obs, _ = env.reset(seed=1000, options={"bag_state": "i"})
    for key in ("joints", "tactile"):
        bad = dict(obs, **{key: obs[key].copy()})
        bad[key].flat[0] = np.inf
        policy.reset()
        with pytest.raises(ValueError, match=rf"obs\['{key}'\]: .*inf"):
            policy.act(bad)


# ---- 16. the meshcat server ends with its parent ------------------------------------------------


_VIEWER_PARENT = """
import time
from zipdpl.sim.meshcat_server import start_visualizer
vis = start_visualizer()
print("server", vis.window.server_proc.pid, flush=True)
time.sleep(60)
"""


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads Linux's /proc")
def test_the_meshcat_server_ends_with_its_parent():
    import signal

    parent = subprocess.Popen(
        [sys.executable, "-c", _VIEWER_PARENT], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    server = None
    try:
        for line in parent.stdout:  # meshcat prints its URL first
            if line.startswith(b"server "):
                server = int(line.split()[1])
                break
        assert server is not None, parent.stderr.read().decode()
        parent.kill()  # kill -9: its atexit hook that stops the server does not run
        parent.wait()
        assert _gone(server, 5.0), "the meshcat server outlived its parent"
    finally:
        if server is not None and not _gone(server, 0):
            os.kill(server, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()
        parent.wait()
        parent.stdout.close()
        parent.stderr.close()


# ---- 17. an image size the camera cannot render is refused --------------------------------------


@pytest.mark.parametrize("size", [0, -64, 64.0, True, 10_000])
def test_an_env_image_size_that_cannot_render_is_refused(size):
    from zipdpl.sim import UnzipEnv

    with pytest.raises(ValueError, match=r"image_size: expected an integer"):
        UnzipEnv(image_size=size)


# ---- 18. late errors made early, naming the flag or the file ------------------------------------


def test_collect_and_demo_refuse_a_bad_seed_or_out_before_any_episode(
    tmp_path, monkeypatch, capsys
):
    import zipdpl.sim
    import zipdpl.sim.collect as collect_mod

    monkeypatch.setattr(collect_mod, "UnzipEnv", _refuse("the simulator"))
    monkeypatch.setattr(zipdpl.sim, "UnzipEnv", _refuse("the simulator"))
    (tmp_path / "file").write_text("x")
    for argv, named in (
        (["--seed", "-1"], "--seed: expected an integer >= 0"),
        (["--seed", str(2**63 - 2), "--n", "2"], "--seed"),
        (["--out", str(tmp_path / "file")], "--out"),
        (["--out", str(tmp_path / "file" / "demos")], "--out"),
    ):
        with pytest.raises(SystemExit) as e:
            collect_mod.main(["--out", str(tmp_path / "demos"), *argv])
        assert e.value.code == 2 and named in capsys.readouterr().err
    assert not (tmp_path / "demos").exists()
    assert demo_mod.main(["--seed", "-1", "--out", str(tmp_path / "d")]) == 2
    assert "--seed: expected an integer >= 0" in capsys.readouterr().err


def test_fit_refuses_a_json_folder_before_any_trial(tmp_path, monkeypatch, capsys):
    import zipdpl.fit as fit_mod

    monkeypatch.setattr(fit_mod, "fit", _refuse("the trials"))
    with pytest.raises(SystemExit) as e:
        fit_mod.main(["--checkpoint", str(SHIPPED), "--json", str(tmp_path)])
    assert e.value.code == 2 and "--json" in (err := capsys.readouterr().err) and "folder" in err


def test_reproduce_names_a_row_file_that_is_not_a_row(tmp_path, monkeypatch):
    import zipdpl.sim.collect

    monkeypatch.setattr(zipdpl.sim.collect, "collect", _refuse("collecting the demos"))  # 1st
    rows = tmp_path / "rows"
    rows.mkdir()
    (rows / "D_s0.json").write_text('{"name": "D", "seed": 0, "succ')  # a truncated write
    kw = dict(data=str(tmp_path / "MISSING"), out=str(tmp_path / "out"), doc=None, chart=None)
    with pytest.raises(ValueError, match=r"D_s0\.json: not a result row"):
        reproduce_mod.reproduce("D", [0], "fast", rows_dir=rows, **kw)
    (rows / "D_s0.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"D_s0\.json: not a result row .*list"):
        reproduce_mod.load_rows(rows)


def test_evaluate_keeps_its_results_when_the_json_cannot_be_written(tmp_path, monkeypatch, capsys):
    import errno

    real = evaluate_mod._write_json
    out = tmp_path / "res.json"

    def full(res, f):  # the disk that holds --json is full; the fallback folder's is not
        if Path(f.name).parent == out.parent:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(res, f)

    monkeypatch.setattr(evaluate_mod, "_write_json", full)
    monkeypatch.setattr(evaluate_mod, "FALLBACK_DIR", tmp_path / "fallback", raising=False)
    argv = ["--stand-still", "--trials", "1", "--states", "i", "--max-ticks", "1"]
    assert evaluate_mod.main([*argv, "--json", str(out)]) == 1
    err = capsys.readouterr().err
    (kept,) = (tmp_path / "fallback").glob("*.json")
    assert str(out) in err and "No space left" in err and str(kept) in err
    assert not out.exists()
    import json

    assert len(json.loads(kept.read_text())["rows"]) == 1


def test_evaluate_keeps_the_finished_trials_when_one_raises(tmp_path, monkeypatch, capsys):
    """A trial that raises (a model computing NaN, a bug) ends the evaluation with a message
    that names it, not a traceback, and the other trials' rows are kept in the fallback file;
    before, every finished trial was lost."""
    import json

    from zipdpl.sim.expert import StandStill

    class Flaky(StandStill):  # raises on its 5th tick of the trial of seed 1001
        def reset(self):
            self.ticks = 0

        def act(self, obs):
            self.ticks += 1
            if self.ticks == 5 and evaluate_mod._TRIAL_SEED[0] == 1001:
                raise ValueError("NaN in the model's output")
            return super().act(obs)

    real = evaluate_mod._run_job

    def job(j):  # note which trial is running (one worker: this process)
        evaluate_mod._TRIAL_SEED[0] = j[0]
        return real(j)

    monkeypatch.setattr(evaluate_mod, "_TRIAL_SEED", [None], raising=False)
    monkeypatch.setattr(evaluate_mod, "_run_job", job)
    monkeypatch.setattr(evaluate_mod, "FALLBACK_DIR", tmp_path / "fallback", raising=False)
    from zipdpl.jobs import JobsFailed

    with pytest.raises(JobsFailed, match="1 of the 3 trials failed, the first trial seed 1001"):
        evaluate_mod.evaluate(Flaky(), trials=3, states=["i"], max_ticks=8, progress_bar=False)
    (kept,) = (tmp_path / "fallback").glob("*.json")
    saved = json.loads(kept.read_text())
    assert [r["seed"] for r in saved["rows"]] == [1000, 1002] and saved["complete"] is False
    assert "trial seed 1001" in saved["failed"][0]


def test_evaluate_leaves_the_callers_random_state_and_reads_states_as_a_list():
    """The trials run in this process (one worker) without moving the caller's torch
    generator (a model built there draws initial weights); a state given as a string, or no
    state, is refused naming ``states``."""
    from zipdpl.checkpoint import SHIPPED

    torch.manual_seed(0)
    want = torch.rand(1)
    torch.manual_seed(0)
    evaluate_mod.evaluate(str(SHIPPED), trials=1, states=["i"], max_ticks=2, progress_bar=False)
    assert torch.equal(torch.rand(1), want)
    for states in ("iii", []):
        with pytest.raises(ValueError, match="states: expected a list of bag states"):
            evaluate_mod.evaluate(str(SHIPPED), trials=1, states=states)


# ---- 19. training: one run per folder, flags named, nothing claimed that did not happen --------
# (each test drives the command through ``zipdpl.__main__.main``, as a user would)


def _train(argv) -> int:
    from zipdpl.__main__ import main

    return main(["train", *argv])


def _training_in(demos, folder: Path):
    """A second process training into ``folder`` (long enough to outlast the test), returned
    once it is in its loop (its first log row written)."""
    argv = ["-m", "zipdpl", "train", *_tiny_train_argv(demos, folder, 10_000)]
    proc = subprocess.Popen([sys.executable, *argv], stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not (folder / "log.jsonl").exists():
        assert proc.poll() is None and time.time() < deadline, "the first training did not start"
        time.sleep(0.1)
    return proc


def test_the_run_lock_keeps_out_another_thread_and_nests_in_its_own(tmp_path):
    """``flock`` knows processes, not threads: a second thread of the process is refused while
    the first holds the folder (a Jupyter widget's callback runs in one), the first thread may
    take it again inside, and the lock is the system's until the outermost block ends (another
    process cannot take it in between), then free."""
    import threading

    from zipdpl.runlock import RunFolderBusy, run_lock

    folder = tmp_path / "run"
    other = "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDONLY)\n" \
        "try: fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB); print('free')\n" \
        "except BlockingIOError: print('held')"  # fmt: skip

    def another_process():
        out = subprocess.run([sys.executable, "-c", other, str(folder)], capture_output=True)
        return out.stdout.decode().strip()

    seen = []

    def second_thread():
        try:
            with run_lock(folder):
                seen.append("in")
        except RunFolderBusy as e:
            seen.append(str(e))

    with run_lock(folder):
        with run_lock(folder):  # the same thread: nested
            pass
        assert another_process() == "held"  # the inner block's end did not let go
        t = threading.Thread(target=second_thread)
        t.start()
        t.join()
        assert another_process() == "held"
    assert len(seen) == 1 and "another thread" in seen[0]
    assert another_process() == "free"
    second_thread()  # now that the first let go, a thread takes it
    assert seen[-1] == "in"


def test_a_second_training_into_a_busy_run_folder_is_refused(demos, tmp_path, capsys):
    run = tmp_path / "run"
    first = _training_in(demos, run)
    try:
        assert _train([*_tiny_train_argv(demos, run, 1), "--overwrite"]) == 2
        assert _train([*_tiny_train_argv(demos, run, 10_000), "--resume"]) == 2
        assert first.poll() is None  # the first training goes on, its files untouched
    finally:
        first.kill()
        first.wait()
    assert capsys.readouterr().err.count("another training is writing") == 2
    epochs = [r["epoch"] for r in read_log(run / "log.jsonl")]
    assert epochs == list(range(len(epochs)))  # one run's rows, none interleaved
    # the lock goes with its process, however it ended (kill -9 here): the folder trains now
    assert _train([*_tiny_train_argv(demos, run, 1), "--overwrite"]) == 0


def test_an_empty_out_is_refused_and_nothing_lands_in_the_current_folder(
    demos, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    argv = _tiny_train_argv(demos, "", 1)
    with pytest.raises(SystemExit) as e:
        _train(argv)
    assert e.value.code == 2 and "--out" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_resume_of_a_finished_run_trains_nothing_and_says_so(demos, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(_tiny_train_argv(demos, run, 2)) == 0
    before = (run / "checkpoint.pt").read_bytes()
    capsys.readouterr()
    assert _train([*_tiny_train_argv(demos, run, 1), "--resume"]) == 2  # fewer epochs than done
    err = capsys.readouterr().err
    assert "trained 2 epochs already" in err and "stays at epoch 2" in err
    assert _train([*_tiny_train_argv(demos, run, 2), "--resume"]) == 0  # as many as done
    out = capsys.readouterr().out
    assert "nothing to do" in out and "trained D" not in out
    assert (run / "checkpoint.pt").read_bytes() == before


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--threads", "0"),
        ("--seed", "-5"),
        ("--alpha-start", "nan"),
        ("--betas", "0.9"),
        ("--betas", "0.9,1.5"),
    ],  # fmt: skip
)
def test_bad_training_flags_are_refused_naming_the_flag(
    demos, tmp_path, monkeypatch, capsys, flag, value
):
    import zipdpl.train

    monkeypatch.setattr(zipdpl.train, "DemoDataset", _refuse("loading the demos"))
    with pytest.raises(SystemExit) as e:
        _train([*_tiny_train_argv(demos, tmp_path / "run", 1), flag, value])
    assert e.value.code == 2 and f"{flag}:" in capsys.readouterr().err


def test_an_out_that_is_a_file_or_read_only_is_refused_before_training(
    demos, tmp_path, monkeypatch, capsys
):
    import zipdpl.train

    monkeypatch.setattr(zipdpl.train, "DemoDataset", _refuse("loading the demos"))
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    assert _train(_tiny_train_argv(demos, afile, 1)) == 2
    assert f"--out: {afile} is a file" in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    real_mkstemp = tempfile.mkstemp  # as root every folder is writable: a user's view of one

    def mkstemp(*args, dir=None, **kw):
        if Path(dir) == ro:
            raise PermissionError(13, "Permission denied")
        return real_mkstemp(*args, dir=dir, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    assert _train(_tiny_train_argv(demos, ro, 1)) == 2
    assert f"--out: cannot make a file in {ro} (Permission denied)" in capsys.readouterr().err
    assert _train(_tiny_train_argv(demos, "/proc/zipdpl-run", 1)) == 2  # root may, /proc not
    assert "--out: cannot make /proc/zipdpl-run: cannot make a file in /proc" in (
        capsys.readouterr().err
    )


def test_a_release_path_that_is_a_folder_is_refused_before_training(demos, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train([*_tiny_train_argv(demos, run, 1), "--release", str(tmp_path)]) == 2
    assert "--release" in capsys.readouterr().err and not (run / "log.jsonl").exists()


def test_a_finished_averaging_run_releases_either_arm_without_training(demos, tmp_path, capsys):
    """``--resume --release P --release-weights last`` on a finished averaging run writes the
    last epoch's weights (the run's ``weights_in_training``) and trains nothing; the default
    writes the average."""
    run = tmp_path / "run"
    argv = [*_tiny_train_argv(demos, run, 2), "--average-epochs", "2"]
    assert _train(argv) == 0
    ckpt, log = load_checkpoint(run / "checkpoint.pt"), (run / "log.jsonl").read_bytes()
    for weights, key in (("last", "weights_in_training"), ("kept", "model")):
        out = tmp_path / f"{weights}.pt"
        flags = ["--resume", "--release", str(out), "--release-weights", weights]
        assert _train([*argv, *flags]) == 0
        assert "nothing to do" in capsys.readouterr().out
        got = load_checkpoint(out)["model"]
        assert all(torch.equal(got[k], v) for k, v in ckpt[key].items()), weights
    assert (run / "log.jsonl").read_bytes() == log  # no epoch trained
    assert _train([*argv, "--resume", "--release-weights", "last"]) == 2  # nothing to write to
    assert "expected --release PATH beside it" in capsys.readouterr().err
    assert not all(torch.equal(ckpt["model"][k], v) for k, v in ckpt["weights_in_training"].items())


def test_a_full_disk_while_saving_keeps_the_last_checkpoint_and_says_so(
    demos, tmp_path, monkeypatch, capsys
):
    import zipdpl.train

    real, saves = zipdpl.train.save_checkpoint, []

    def full_disk(path, payload):
        saves.append(payload["epoch"])
        if len(saves) == 2:
            raise OSError(28, "No space left on device")
        return real(path, payload)

    monkeypatch.setattr(zipdpl.train, "save_checkpoint", full_disk)
    run = tmp_path / "run"
    assert _train(_tiny_train_argv(demos, run, 3)) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and "(epoch 1) is kept" in err
    assert load_checkpoint(run / "checkpoint.pt")["epoch"] == 1


def test_a_corrupt_optimizer_or_rng_state_is_refused_on_resume_naming_the_file(
    demos, tmp_path, capsys
):
    for key, bad in (("rng", torch.zeros(3, dtype=torch.uint8)), ("optimizer", {"state": {}})):
        run = tmp_path / key
        assert _train(_tiny_train_argv(demos, run, 1)) == 0
        ckpt = load_checkpoint(run / "checkpoint.pt")
        ckpt[key] = bad
        torch.save(ckpt, run / "checkpoint.pt")
        capsys.readouterr()
        assert _train([*_tiny_train_argv(demos, run, 2), "--resume"]) == 2
        err = capsys.readouterr().err
        assert str(run / "checkpoint.pt") in err and "cannot be restored" in err, err


def test_ctrl_c_in_training_says_which_checkpoint_is_kept_and_how_to_resume(
    demos, tmp_path, monkeypatch, capsys
):
    import zipdpl.train

    real = zipdpl.train._append_log

    def interrupt(path, row):
        real(path, row)
        if row["epoch"] == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(zipdpl.train, "_append_log", interrupt)
    run = tmp_path / "run"
    assert _train(_tiny_train_argv(demos, run, 3)) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "(epoch 1) is kept" in err and "--resume" in err


# ---- 20. figures are written as every other output: whole or not at all ------------------------


def test_a_figure_killed_while_written_leaves_the_old_one(tmp_path, monkeypatch):
    """The loss plot (``plot_log``) and the demo's snapshots (``snapshot_figure``) are written
    to a temporary file and renamed (zipdpl/atomic.py): a write that fails half-way leaves the
    file there before, whole, and no temporary file behind."""
    import json as json_mod

    import matplotlib.figure
    import numpy as np

    from zipdpl.demo import snapshot_figure
    from zipdpl.train import plot_log

    log = tmp_path / "log.jsonl"
    rows = [{"epoch": e, "total": 1.0 / (e + 1), "alpha": 1e-4} for e in range(3)]
    log.write_text("".join(json_mod.dumps(r) + "\n" for r in rows))
    real = matplotlib.figure.Figure.savefig

    def half(self, fname, *args, **kwargs):  # writes a few bytes of it, then fails
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError("disk full")

    n, k = 3, 8  # a trial of three ticks, as the demo's recorder keeps it (zipdpl/demo.py)
    history = {"points": np.full((k, 2), 0.5), "predicted_points": np.full((k, 2), 0.5),
               "predicted_image": np.zeros((64, 64, 3))}  # fmt: skip
    rec = {
        "image": [np.zeros((64, 64, 3), np.uint8)] * n,
        "tactile": [np.zeros((2, 4, 4, 3))] * n,
        "outside": {0: np.zeros((16, 16, 3), np.uint8)},
        "history": [history] * n,
        "summary": {"bag_state": "i", "seed": 0, "outcome": "opened", "progress": 1.0,
                    "ticks": n, "load_max": 1.0, "load_mean": 1.0},
    }  # fmt: skip
    for name, write in (
        ("loss.png", lambda p: plot_log(log, p)),
        ("snapshots_i.png", lambda p: snapshot_figure(rec, p)),
    ):
        path = tmp_path / name
        path.write_bytes(b"the old figure")
        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half)
        with pytest.raises(OSError, match="disk full"):
            write(path)
        monkeypatch.setattr(matplotlib.figure.Figure, "savefig", real)
        assert path.read_bytes() == b"the old figure", name
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(f".{name}")] == [], name


def test_a_controller_that_workers_cannot_receive_is_refused_by_name():
    """``evaluate(controller, workers=2)``: the controller goes to each worker by pickle; one
    defined inside a function does not pickle, and is refused before any worker starts (it was a
    raw AttributeError from the pool)."""
    from zipdpl.sim.expert import StandStill

    class Local(StandStill):  # a class inside a function: pickle cannot find it
        pass

    with pytest.raises(ValueError, match=r"checkpoint \(a controller\): .* does not pickle"):
        evaluate_mod.evaluate(Local(), trials=1, states=["i"], workers=2, max_ticks=2)


# ---- a command's refusal names the flag the user typed, not the function's parameter ---------


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--warmup", "-1"], "--warmup: expected an integer >= 0 ticks, got -1"),
        (["--trials", "0"], "--trials: expected an integer >= 1, got 0"),
        (["--workers", "0"], "--workers: expected an integer >= 1, got 0"),
        (["--seed", "-1"], "--seed: expected an integer >= 0, got -1"),
        (["--states", "i,iv"], "--states: expected bag states among"),
    ],
)
def test_evaluate_and_fit_refusals_name_the_flags(argv, flag, monkeypatch, capsys):
    import zipdpl.fit as fit_mod
    import zipdpl.sim

    monkeypatch.setattr(zipdpl.sim, "UnzipEnv", _refuse("the simulator"))
    assert evaluate_mod.main(["--checkpoint", str(SHIPPED), *argv]) == 2
    assert flag in capsys.readouterr().err
    if argv[0] in ("--warmup", "--workers"):  # not flags of fit
        return
    with pytest.raises(SystemExit) as e:
        fit_mod.main(["--checkpoint", str(SHIPPED), *argv])
    assert e.value.code == 2 and flag in capsys.readouterr().err


# ---- the ablation's commands and the studies refuse their inputs before any run -------------


def test_reproduce_and_sweep_refuse_their_folders_and_demos_before_any_run(
    demos, tmp_path, monkeypatch, capsys
):
    """A file as --out, --runs or --data, demos that no run could read, and --threads 0 are
    refused before the first run, naming the flag (they were a traceback in every run)."""
    import zipdpl.sweep as sweep_mod

    monkeypatch.setattr(reproduce_mod, "train_and_evaluate", _refuse("training"))
    monkeypatch.setattr(sweep_mod, "run_job", _refuse("training"))
    afile = tmp_path / "afile"
    afile.write_text("junk")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "demo.npz").write_text("junk")
    base = ["--models", "D", "--seeds", "0", "--setting", "fast"]
    for argv, named in (
        (["--data", str(demos), "--out", str(afile)], f"--out: {afile} is a file"),
        (["--data", str(afile), "--out", str(tmp_path / "r")], f"--data: {afile} is a file"),
        (["--data", str(broken), "--out", str(tmp_path / "r")], "demo.npz: not a readable demo"),
    ):
        assert reproduce_mod.main([*base, *argv]) == 2
        assert named in capsys.readouterr().err
    base = ["--variant", "D+num_points=4", "--seeds", "0", "--data", str(demos)]
    base += ["--rows", str(tmp_path / "rows"), "--table", str(tmp_path / "t.md")]
    for argv, named in (
        (["--threads", "0"], "--threads: expected None or an integer >= 1, got 0"),
        (["--runs", str(afile)], f"--runs: {afile} is a file"),
        (["--data", str(broken)], "demo.npz: not a readable demo"),
    ):
        assert sweep_mod.main([*base, *argv]) == 2
        assert named in capsys.readouterr().err


def test_a_switch_of_the_model_takes_true_or_false_only(capsys):
    """A bool field given another value ("foo" from --set, 1) is refused: it read as True."""
    from zipdpl.model import ModelConfig

    for value in ("foo", 1, None):
        with pytest.raises(
            ValueError, match=f"heatmap_weighting: expected True or False, got {value!r}"
        ):
            ModelConfig(heatmap_weighting=value)
    assert ModelConfig(heatmap_weighting=False).heatmap_weighting is False
    with pytest.raises(SystemExit):
        config_from_args(["--set", "use_smt=maybe"])
    assert "--set use_smt=maybe: expected True or False, got 'maybe'" in capsys.readouterr().err


def test_a_warmup_as_long_as_a_trial_and_a_negative_seed_are_refused(monkeypatch, capsys):
    import zipdpl.sim
    from zipdpl.research import alone

    monkeypatch.setattr(zipdpl.sim, "UnzipEnv", _refuse("the simulator"))
    assert evaluate_mod.main(["--checkpoint", str(SHIPPED), "--warmup", "200"]) == 2
    assert "--warmup: expected fewer than a trial's 200 ticks, got 200" in capsys.readouterr().err
    for flag in (["--warmup", "5"], ["--no-command-offset"], ["--allow-other-scene"]):
        with pytest.raises(SystemExit):  # the baseline has no policy that they would set
            evaluate_mod.main(["--stand-still", *flag])
        assert f"{flag[0]}: a setting of a checkpoint's policy" in capsys.readouterr().err
    with pytest.raises(ValueError, match="warmup_ticks: expected fewer than a trial's 200"):
        demo_mod.demo(SHIPPED, "not-made", warmup_ticks=500)
    with pytest.raises(ValueError, match="seed: expected an integer >= 0, got -1"):
        alone.train_on("not-read.pt", ["lstm"], seed=-1)


def test_a_model_of_other_joints_than_the_demos_is_refused_before_training(
    demos, tmp_path, monkeypatch, capsys
):
    import zipdpl.train

    monkeypatch.setattr(zipdpl.train, "DeepPredictiveModel", _refuse("building the model"))
    assert _train([*_tiny_train_argv(demos, tmp_path / "run", 1), "--set", "joints=3"]) == 2
    err = capsys.readouterr().err
    assert f"--set joints=3: the model takes 3 joints, the demos in {demos} have 8" in err
