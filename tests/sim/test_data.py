"""Demo files: format round trip, atomic writes, clear errors; the collect command at tiny size."""

import zipfile
from pathlib import Path

import numpy as np
import pytest

from zipdpl.data import load_demo, save_demo
from zipdpl.sim import collect


def fake_demo(t=5):
    rng = np.random.default_rng(0)
    return {
        "image": rng.integers(0, 255, (t, 64, 64, 3), dtype=np.uint8),
        "tactile": rng.normal(size=(t, 2, 4, 4, 3)).astype(np.float32),
        "joints": rng.normal(size=(t, 8)).astype(np.float32),
        "action": rng.normal(size=(t, 8)).astype(np.float32),
        "load": np.ones(t, np.float32),
        "progress": np.linspace(0, 1, t, dtype=np.float32),
        "bag_state": "ii",
        "seed": 3,
        "success": True,
        "final_progress": 0.99,
        "scene_version": "1",
    }


def test_round_trip(tmp_path):
    d = fake_demo()
    p = save_demo(tmp_path / "a" / "demo.npz", **d)
    out = load_demo(p)
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(out[k], v)
            assert out[k].dtype == v.dtype
        else:
            assert out[k] == v and type(out[k]) is type(v)
    assert [f.name for f in (tmp_path / "a").iterdir()] == ["demo.npz"]  # no temp file left


def test_optional_joint_labels_round_trip_and_are_checked(tmp_path):
    d = fake_demo()
    d["joints_target"] = d["joints"] + 1.0
    out = load_demo(save_demo(tmp_path / "demo.npz", **d))
    np.testing.assert_array_equal(out["joints_target"], d["joints_target"])
    assert "joints_target" not in load_demo(save_demo(tmp_path / "plain.npz", **fake_demo()))
    d["joints_target"] = np.zeros((4, 8), np.float32)
    with pytest.raises(ValueError, match="'joints_target' has 4 ticks"):
        save_demo(tmp_path / "bad.npz", **d)
    d["joints_target"] = np.zeros((5, 7), np.float32)
    with pytest.raises(ValueError, match=r"'joints_target' has shape \(5, 7\)"):
        save_demo(tmp_path / "bad.npz", **d)


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        save_demo(tmp_path / "demo.npz", **fake_demo())
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("image", np.zeros((5, 64, 64, 3), np.float32), "'image' has dtype float32"),
        ("tactile", np.zeros((5, 2, 16, 3), np.float32), r"'tactile' has shape \(5, 2, 16, 3\)"),
        ("joints", np.zeros((4, 8), np.float32), "'joints' has 4 ticks"),
        ("bag_state", "iv", "'bag_state'"),
    ],
)
def test_save_rejects_malformed_fields(tmp_path, field, value, match):
    d = fake_demo()
    d[field] = value
    with pytest.raises(ValueError, match=match):
        save_demo(tmp_path / "demo.npz", **d)


def test_load_names_file_and_field(tmp_path):
    d = fake_demo()
    d.pop("load")
    p = tmp_path / "foreign.npz"
    np.savez(p, **d)
    with pytest.raises(ValueError, match=r"foreign\.npz.*missing.*'load'"):
        load_demo(p)
    d = fake_demo()
    d["joints"] = d["joints"].astype(np.float64)
    np.savez(p, **d)
    with pytest.raises(ValueError, match=r"foreign\.npz.*'joints' has dtype float64"):
        load_demo(p)


def test_truncated_and_non_npz_files(tmp_path):
    p = save_demo(tmp_path / "demo.npz", **fake_demo())
    data = p.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.npz.*truncated or foreign"):
        load_demo(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match=r"text\.npz"):
        load_demo(tmp_path / "text.npz")
    with pytest.raises(ValueError, match="no such demo"):
        load_demo(tmp_path / "missing.npz")
    assert zipfile.is_zipfile(p)


def test_pickled_objects_are_refused(tmp_path):
    d = fake_demo()
    d["bag_state"] = np.array([{"evil": 1}], dtype=object)
    p = tmp_path / "pickle.npz"
    np.savez(p, **d)
    with pytest.raises(ValueError, match=r"pickle\.npz"):
        load_demo(p)


def test_collect_command_writes_valid_demos(tmp_path, capsys):
    assert collect.main(["--n", "1", "--out", str(tmp_path), "--seed", "0"]) == 0
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == 1 and "_i_" in files[0].name
    demo = load_demo(files[0])
    assert demo["image"].shape == (200, 64, 64, 3) and demo["tactile"].shape == (200, 2, 4, 4, 3)
    assert demo["joints"].shape == (200, 8) and demo["success"] and demo["bag_state"] == "i"
    assert demo["progress"][-1] >= 0.98


def test_an_interrupted_collect_is_continued_and_never_trained_on_or_mixed(tmp_path, capsys):
    """A collect killed after its first demo leaves its COLLECTING file: training refuses the
    folder, the same command keeps the demo and writes the rest (the bytes of an uninterrupted
    run's); run again on its finished folder it writes nothing; another seed, fewer demos than
    the folder holds, or a folder of other demos are refused before any episode."""
    from zipdpl.data import COLLECTING, find_demos

    whole = tmp_path / "whole"
    assert collect.main(["--n", "2", "--out", str(whole), "--seed", "0"]) == 0
    names = sorted(p.name for p in whole.glob("*.npz"))
    assert len(names) == 2 and not (whole / COLLECTING).exists()
    assert find_demos(whole) == sorted(whole.glob("*.npz"))
    cut = tmp_path / "cut"  # what a kill after the first demo leaves
    cut.mkdir()
    (cut / names[0]).write_bytes((whole / names[0]).read_bytes())
    (cut / COLLECTING).write_text('{"n": 2, "seed": 0}')
    with pytest.raises(ValueError, match="an interrupted collect .1 demos.*same collect command"):
        find_demos(cut)
    with pytest.raises(SystemExit):
        collect.main(["--n", "2", "--seed", "1", "--out", str(cut)])
    assert f"--out: {cut} holds 1 demo file(s) ({names[0]}, ...) that are not those of a " in (
        capsys.readouterr().err
    )
    assert collect.main(["--n", "2", "--out", str(cut), "--seed", "0"]) == 0
    assert "kept the 1 demos written before, 1 to go" in capsys.readouterr().out
    assert sorted(p.name for p in cut.glob("*.npz")) == names and not (cut / COLLECTING).exists()
    assert all((cut / n).read_bytes() == (whole / n).read_bytes() for n in names)
    stamps = [(whole / n).stat().st_mtime_ns for n in names]
    assert collect.main(["--n", "2", "--out", str(whole), "--seed", "0"]) == 0  # a notebook rerun
    assert "kept the 2 demos written before, 0 to go" in capsys.readouterr().out
    assert [(whole / n).stat().st_mtime_ns for n in names] == stamps  # not written again
    with pytest.raises(SystemExit):
        collect.main(["--n", "1", "--out", str(whole), "--seed", "0"])
    assert "holds 2 demos of a collect with --seed 0, more than --n 1" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.npz").write_bytes((whole / names[0]).read_bytes())
    with pytest.raises(SystemExit):
        collect.main(["--n", "2", "--out", str(other), "--seed", "0"])
    assert "(mine.npz, ...) that are not those of a collect with --seed 0" in (
        capsys.readouterr().err
    )


def test_committed_sample_demos_are_successes_on_this_scene():
    """Each committed demo (data/sample/demos/, what the notebooks and the shipped models train
    on) is a trial the expert won, recorded on the simulator's current scene version, and is the
    seed and bag state its file name says."""
    from zipdpl.sim.env import EPISODE_TICKS, SCENE_VERSION, SUCCESS_PROGRESS

    files = sorted((Path(__file__).parents[2] / "data" / "sample" / "demos").glob("*.npz"))
    assert len(files) >= 3
    states = set()
    for f in files:
        d = load_demo(f)
        states.add(d["bag_state"])
        assert d["scene_version"] == SCENE_VERSION, f.name
        assert d["success"] and d["final_progress"] >= SUCCESS_PROGRESS, f.name
        # the recorded progress reaches the end (held there once the bag was open)
        assert d["progress"][-1] >= np.float32(SUCCESS_PROGRESS), f.name
        assert d["progress"][-1] == np.float32(d["final_progress"]), f.name
        assert len(d["joints"]) == EPISODE_TICKS, f.name
        assert f.name.endswith(f"_{d['bag_state']}_seed{d['seed']}.npz"), f.name
    assert states == {"i", "ii", "iii"}
    assert sum(f.stat().st_size for f in files) < 25e6
