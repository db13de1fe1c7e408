"""Training data: scaling to [0, 1] against numpy, the split by demo, input noise, clear errors."""

import numpy as np
import pytest
import torch

from zipdpl.data import (
    MARGIN,
    Bounds,
    DemoDataset,
    add_noise,
    find_demos,
    load_demo,
    save_demo,
    split_demos,
)


def test_joint_bounds_map_the_demo_range_to_margins(demos):
    files = find_demos(demos)
    raw = np.concatenate([load_demo(f)["joints"] for f in files]).astype(np.float64)
    ds = DemoDataset(files)
    y = ds.bounds.scale_joints(raw).double().numpy()
    lo, hi = raw.min(0), raw.max(0)
    moving = hi - lo > 1e-3  # the arm joints; the gripper barely moves
    assert moving[:7].all() and not moving[7]
    # an independent computation: the min maps to MARGIN, the max to 1 - MARGIN
    np.testing.assert_allclose(y.min(0)[moving], MARGIN, atol=1e-5)
    np.testing.assert_allclose(y.max(0)[moving], 1 - MARGIN, atol=1e-5)
    # the near-constant gripper gets the minimum range, centred: about 0.5, no division by ~0
    assert np.all(np.abs(y[:, 7] - 0.5) < 0.05)


def test_round_trip_and_channel_layout(demos):
    files = find_demos(demos)
    ds = DemoDataset(files)
    b = ds.bounds
    d = load_demo(files[1])
    j = b.scale_joints(d["joints"])
    np.testing.assert_allclose(b.unscale_joints(j).numpy(), d["joints"], atol=1e-6)
    t = b.scale_tactile(d["tactile"])  # (T, 6, 4, 4)
    np.testing.assert_allclose(b.unscale_tactile(t).numpy(), d["tactile"], atol=1e-5)
    # channel finger * 3 + axis, by hand with numpy: finger 1, axis 2 (shear_2) is channel 5
    lo, hi = b.tactile_lo[5].item(), b.tactile_hi[5].item()
    want = (d["tactile"][:, 1, :, :, 2] - lo) / (hi - lo)
    np.testing.assert_allclose(t[:, 5].numpy(), want, atol=1e-5)
    item = ds[1]
    assert item["image"].shape == (20, 3, 64, 64) and item["image"].dtype == torch.float32
    np.testing.assert_allclose(
        item["image"][3, 0].numpy(), d["image"][3, :, :, 0] / 255.0, atol=1e-6
    )


def test_constant_channel_does_not_divide_by_zero():
    demo = {
        "joints": np.tile(np.arange(8, dtype=np.float32), (10, 1)),  # every joint constant
        "tactile": np.zeros((10, 2, 4, 4, 3), np.float32),  # no contact at all
    }
    b = Bounds.fit([demo])
    assert torch.isfinite(b.scale_joints(demo["joints"])).all()
    np.testing.assert_allclose(b.scale_joints(demo["joints"]).numpy(), 0.5, atol=2e-4)  # float32
    np.testing.assert_allclose(b.scale_tactile(demo["tactile"]).numpy(), 0.5, atol=1e-6)


def test_bounds_survive_a_checkpoint_dict(demos):
    b = DemoDataset(find_demos(demos)).bounds
    b2 = Bounds.from_dict(b.to_dict())
    x = np.random.default_rng(0).normal(size=(4, 8)).astype(np.float32)
    assert torch.equal(b.scale_joints(x), b2.scale_joints(x))
    with pytest.raises(ValueError, match="hi > lo"):
        Bounds(np.ones(8), np.ones(8), np.zeros(6), np.ones(6))


def test_split_by_demo_one_per_state(demos):
    files = find_demos(demos)
    train, val = split_demos(files, 3, seed=0)
    assert len(val) == 3 and len(train) == 3 and not set(train) & set(val)
    assert sorted(load_demo(f)["bag_state"] for f in val) == ["i", "ii", "iii"]
    assert split_demos(files, 3, seed=0) == (train, val)  # deterministic
    assert split_demos(files, 0) == (files, [])
    with pytest.raises(ValueError, match="val: expected an integer from 0 to 5"):
        split_demos(files, 6)


def test_noise_on_inputs_only_and_clipped():
    batch = {
        "image": torch.full((2, 5, 3, 64, 64), 0.5),
        "joints": torch.full((2, 5, 8), 0.5),
        "tactile": torch.full((2, 5, 6, 4, 4), 0.5),
    }
    g = torch.Generator().manual_seed(0)
    noisy = add_noise(batch, 0.02, 0.3, generator=g)
    assert torch.equal(batch["image"], torch.full_like(batch["image"], 0.5))  # not in place
    assert torch.equal(noisy["tactile"], batch["tactile"])  # tactility is left clean
    assert abs(noisy["image"].std().item() - 0.02) < 0.002
    assert noisy["joints"].min() >= 0 and noisy["joints"].max() <= 1  # 0.3 std clips at 0, 1


def test_errors_for_bad_folders_and_files(tmp_path, demos):
    with pytest.raises(ValueError, match="no such folder of demos"):
        find_demos(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no demo files"):
        find_demos(tmp_path / "empty")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    np.savez(foreign / "x.npz", weights=np.zeros(3))
    with pytest.raises(ValueError, match="missing field"):
        DemoDataset(find_demos(foreign))
    trunc = tmp_path / "trunc"
    trunc.mkdir()
    raw = (demos / sorted(p.name for p in demos.iterdir())[0]).read_bytes()
    (trunc / "t.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="truncated or foreign"):
        DemoDataset(find_demos(trunc))


def test_mismatched_demos_are_refused(tmp_path, demos):
    files = find_demos(demos)
    d = load_demo(files[0])
    short = {k: (v[:10] if isinstance(v, np.ndarray) else v) for k, v in d.items()}
    save_demo(tmp_path / "short.npz", **short)
    with pytest.raises(ValueError, match="same length"):
        DemoDataset([files[1], tmp_path / "short.npz"])
    save_demo(tmp_path / "old.npz", **{**d, "scene_version": "0"})
    with pytest.raises(ValueError, match="scene version"):
        DemoDataset([files[1], tmp_path / "old.npz"])


def test_command_offset_is_the_gripper_squeeze(demos):
    files = find_demos(demos)
    ds = DemoDataset(files)
    off = ds.command_offset.numpy()
    # by hand with numpy: the mean over every demo's ticks of what was commanded at t beyond what
    # the joints reached at t + 1, action_t - joints_{t+1}
    gaps = []
    for f in files:
        d = load_demo(f)
        gaps.append(d["action"][:-1].astype(np.float64) - d["joints"][1:].astype(np.float64))
    np.testing.assert_allclose(off, np.concatenate(gaps).mean(axis=0), rtol=1e-5, atol=1e-8)
    # what it is: the demos command the gripper shut (0) while its fingers stand ~0.7 mm apart on
    # the 3-mm puller (each pad's skin, 20000 N/m, squeezed by 1.1 mm under the 22-N grip)
    d = load_demo(files[0])
    assert np.all(d["action"][:, 7] == 0) and np.all(np.abs(d["joints"][:, 7] - 0.00073) < 1e-4)
    assert -0.0009 < off[7] < -0.0006


def test_windows_are_the_demo_ticks_they_name(demos):
    files = find_demos(demos)
    ds = DemoDataset(files)
    b = ds.batch([4, 1], starts=[3, 11], length=6)
    assert b["image"].shape == (2, 6, 3, 64, 64) and b["joints"].shape == (2, 6, 8)
    d = load_demo(files[1])  # by hand with numpy, from the file: demo 1's ticks 11..16
    np.testing.assert_allclose(
        b["image"][1].numpy(), d["image"][11:17].transpose(0, 3, 1, 2) / 255.0, atol=1e-6
    )
    np.testing.assert_allclose(
        b["joints"][1].numpy(), ds.bounds.scale_joints(d["joints"][11:17]).numpy(), atol=1e-6
    )
    tac = ds.bounds.scale_tactile(load_demo(files[4])["tactile"][3:9]).numpy()
    np.testing.assert_allclose(b["tactile"][0].numpy(), tac, atol=1e-6)
    with pytest.raises(ValueError, match="do not fit"):
        ds.batch([0], starts=[16], length=6)  # 16 + 6 > 20 ticks
    with pytest.raises(ValueError, match="one start per index"):
        ds.batch([0, 1], starts=[0], length=6)


def test_own_joint_labels_replace_the_next_joints_as_targets(demos, tmp_path):
    """A demo with ``joints_target`` (a blended rollout) is trained toward those labels; the
    others toward their own joints. Checked against the combined loss given the labels by hand."""
    from tiny import TINY

    from zipdpl.losses import combined_loss
    from zipdpl.model import DeepPredictiveModel, get_variant
    from zipdpl.train import Batch, batch_loss

    files = find_demos(demos)[:2]
    d = load_demo(files[1])
    d["joints_target"] = d["joints"].copy()
    d["joints_target"][1:, :7] += 0.01  # rad: labels 10 mrad off the measured joints
    save_demo(tmp_path / files[1].name, **d)
    plain = DemoDataset(files)
    assert not plain.has_joints_target and "joints_target" not in plain.batch([0, 1])
    ds = DemoDataset([files[0], tmp_path / files[1].name], bounds=plain.bounds)
    b = ds.batch([0, 1])
    np.testing.assert_array_equal(b["joints_target"][0].numpy(), b["joints"][0].numpy())
    want = ds.bounds.scale_joints(d["joints_target"]).clamp(0, 1).numpy()
    np.testing.assert_allclose(b["joints_target"][1].numpy(), want, atol=1e-6)
    assert not np.allclose(b["joints_target"][1].numpy(), b["joints"][1].numpy(), atol=1e-3)
    w = ds.batch([1, 0], starts=[2, 5], length=6)
    np.testing.assert_allclose(w["joints_target"][0].numpy(), want[2:8], atol=1e-6)

    torch.manual_seed(0)
    model = DeepPredictiveModel(get_variant("D", **TINY)).eval()
    with torch.no_grad():
        batch = Batch(b, b, torch.tensor([0, 1]), None, ds, None, (0.0, 0.0))  # no noise
        got = float(batch_loss(model, batch, alpha=0.1).joints)
        out = model(b["image"], b["tactile"], b["joints"])
        labels = combined_loss(out, b["image"], b["tactile"], b["joints_target"], 0.1, model.smt)
        nexts = combined_loss(out, b["image"], b["tactile"], b["joints"], 0.1, model.smt)
    assert got == pytest.approx(float(labels.joints), rel=1e-6)
    assert got != pytest.approx(float(nexts.joints), rel=1e-5)  # (an untrained model: close)


def test_commands_as_labels(demos):
    """labels="commands": the label of the prediction made at t is the arm's command of tick t
    (the gripper keeps its measured opening), so the command offset is 0 on the arm and the
    gripper's squeeze as before; both by hand from the files."""
    files = find_demos(demos)
    ds = DemoDataset(files, labels="commands")
    raw = [load_demo(f) for f in files]
    want = np.stack([np.concatenate([d["joints"][:1], d["action"][:-1]]) for d in raw])
    want[..., 7] = np.stack([d["joints"][:, 7] for d in raw])  # the gripper: measured
    lo, hi = ds.bounds.joints_lo.numpy(), ds.bounds.joints_hi.numpy()
    got = ds.batch(range(len(files)))["joints_target"].numpy() * (hi - lo) + lo
    np.testing.assert_allclose(got, np.clip(want, lo, hi), atol=2e-6)
    off = ds.command_offset.numpy()
    assert np.all(off[:7] == 0.0)
    squeeze = np.concatenate([d["action"][:-1, 7] - d["joints"][1:, 7] for d in raw]).mean()
    assert off[7] == pytest.approx(squeeze, rel=1e-5)
    with pytest.raises(ValueError, match="labels: expected one of"):
        DemoDataset(files, labels="actions")
