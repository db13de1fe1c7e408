"""meshcat static HTML shows MuJoCo's pose of every geom at every recorded frame, with per-frame
cloth; the viewer mirrors every visible geom; the bench command runs and reports its fields."""

import re
from collections import Counter

import numpy as np
import pytest
from meshcat_html import (
    animation_tracks,
    assert_frames_show,
    commands,
    geom_poses,
    static_transforms,
)

from zipdpl.sim import bench
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode
from zipdpl.sim.viewer import record_html


def keep_frames(env, geoms, every, frames):
    """An ``on_tick`` hook that keeps MuJoCo's pose of ``geoms`` at each frame an
    ``HtmlRecorder(env, every)`` records: the reset, every ``every`` ticks and the last tick."""

    def hook(tick, obs, info, action):
        if tick % every == 0 or info["done"]:
            frames.append(geom_poses(env, geoms))

    return hook


def drawn_geoms(cmds) -> list:
    """(geom id, name) of every MuJoCo geom a page draws, from its node paths."""
    return [
        (int(m.group(1)), f"geom{m.group(1)}")
        for c in cmds
        if c["type"] == "set_object"
        and (m := re.fullmatch(r"/meshcat/zipdpl/geom(\d+)/s", c["path"]))
    ]


def test_static_html_animation(env, tmp_path):
    path = record_html(
        env,
        ScriptedExpert(env),
        tmp_path / "episode.html",
        seed=0,
        bag_state="iii",
        every=4,
        max_ticks=12,
    )
    assert len(path.read_text()) > 500_000  # the bundled viewer is ~0.86 MB: self-contained
    cmds = commands(path)
    kinds = Counter(c["type"] for c in cmds)
    assert kinds["set_animation"] == 1
    cloth = {c["path"] for c in cmds if c["type"] == "set_object" and "/cloth/" in c["path"]}
    assert len(cloth) == 12 // 4 + 1  # one cloth mesh per recorded frame
    # the same trial again, keeping MuJoCo's poses: every frame of the page shows them, frame 0
    # the state after the reset, every node a rotation of scale 1
    geoms = drawn_geoms(cmds)
    assert len(geoms) > 20
    frames = []
    run_episode(
        env, ScriptedExpert(env), 0, "iii", max_ticks=12, on_tick=keep_frames(env, geoms, 4, frames)
    )
    env.reset(seed=0, options={"bag_state": "iii"})
    at_reset = geom_poses(env, geoms)
    assert len(frames) == 4  # ticks 0, 4, 8, 12
    for p, pose in at_reset.items():  # frame 0 is the state after the reset
        np.testing.assert_array_equal(frames[0][p], pose)
    assert_frames_show(animation_tracks(cmds), static_transforms(cmds), frames)


def test_recorder_built_before_the_reset_shows_the_scene(tmp_path):
    """``make demo`` builds its recorder before the first reset, when MuJoCo has computed no pose
    yet: the file's scene must still be the first frame's, and every frame MuJoCo's poses, every
    node a rotation of scale 1."""
    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.viewer import HtmlRecorder

    env = UnzipEnv()  # a fresh one: never reset, geom_xmat all zeros
    try:
        assert not env.data.geom_xmat.any()
        rec = HtmlRecorder(env, every=5)
        frames = []
        keep = keep_frames(env, rec.viewer.geoms, 5, frames)

        def on_tick(*args):
            rec.on_tick(*args)
            keep(*args)

        run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=10, on_tick=on_tick)
        env.reset(seed=0, options={"bag_state": "i"})  # the same state again, as at tick 0
        at_reset = geom_poses(env, rec.viewer.geoms)
        path = rec.save(tmp_path / "t.html")
        rec.close()
    finally:
        env.close()
    cmds = commands(path)
    assert len(rec.frames) == len(frames) == 3  # the reset, tick 5, tick 10
    assert sorted(rec.viewer.geoms) == sorted(drawn_geoms(cmds))
    for p, pose in at_reset.items():  # frame 0 is the state after the reset
        np.testing.assert_array_equal(frames[0][p], pose)
    assert_frames_show(animation_tracks(cmds), static_transforms(cmds), frames)
    # and the animation moves: the hand's geoms are elsewhere at tick 10
    tracks = animation_tracks(cmds)
    moved = [
        p
        for p in at_reset
        if np.linalg.norm(tracks[p][".position"][-1] - at_reset[p][:3, 3]) > 1e-4
    ]
    assert len(moved) > 5


def test_bench_command(capsys):
    assert bench.main(["sim", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "ticks/s" in out and "physics timestep: 2.0 ms" in out


def test_viewer_mirrors_every_visible_geom(env):
    # Each drawn MuJoCo geom (the arm's capsules and cylinders included) becomes a meshcat object.
    from zipdpl.sim.viewer import MeshcatViewer

    m = env.model
    drawn = {i for i in range(m.ngeom) if m.geom_group[i] < 3 and m.geom_rgba[i][3] > 0}
    viewer = MeshcatViewer(env)
    try:
        mirrored = {i for i, _ in viewer.geoms}
    finally:
        viewer.close()
    arm = {i for i in drawn if m.body(m.geom_bodyid[i]).name.startswith("link")}
    assert arm and arm <= mirrored
    assert mirrored == drawn


def test_bench_reports_its_fields():
    """The fields of ``bench`` and how they follow from the two timed episodes; how fast they are
    is ``make bench``'s to say, not a test's."""
    import mujoco

    from zipdpl.sim.env import CONTROL_HZ, EPISODE_TICKS, UnzipEnv

    r = bench.bench(episodes=1, frames=5)
    assert set(r) == {
        "episode_s",
        "ticks_per_s",
        "real_time_factor",
        "episode_no_render_s",
        "ticks_per_s_no_render",
        "real_time_factor_no_render",
        "render_ms",
        "timestep",
        "physics_steps",
        "mujoco",
    }
    assert r["render_ms"] > 0 and r["episode_s"] > 0 and r["episode_no_render_s"] > 0
    for suffix in ("", "_no_render"):
        ep = r["episode" + suffix + "_s"]
        assert r["ticks_per_s" + suffix] == pytest.approx(EPISODE_TICKS / ep)
        assert r["real_time_factor" + suffix] == pytest.approx(EPISODE_TICKS / CONTROL_HZ / ep)
    env = UnzipEnv()
    try:
        assert r["timestep"] == env.model.opt.timestep
        assert r["physics_steps"] == EPISODE_TICKS * env.n_substeps
    finally:
        env.close()
    assert r["mujoco"] == mujoco.__version__
