"""meshcat static HTML is written with the animation and per-frame cloth; the bench command runs."""

import base64
import re
from collections import Counter

import numpy as np
import umsgpack

from zipdpl.sim import bench
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.viewer import record_html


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
    html = path.read_text()
    assert len(html) > 500_000  # the bundled viewer is ~0.86 MB: self-contained
    cmds = [
        umsgpack.unpackb(base64.b64decode(b))
        for b in re.findall(r'data:application/octet-binary;base64,([^"]+)"', html)
    ]
    kinds = Counter(c["type"] for c in cmds)
    assert kinds["set_animation"] == 1
    cloth = {c["path"] for c in cmds if c["type"] == "set_object" and "/cloth/" in c["path"]}
    assert len(cloth) == 12 // 4 + 1  # one cloth mesh per recorded frame
    assert any("/geom" in c["path"] for c in cmds if c["type"] == "set_object")


def test_recorder_built_before_the_reset_shows_the_scene(tmp_path):
    """``make demo`` builds its recorder before the first reset, when MuJoCo has computed no pose
    yet: the file's scene must still be the first frame's, every node a rotation of scale 1."""
    from meshcat_html import animation_tracks, commands, is_rotation, static_transforms

    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.rollout import run_episode
    from zipdpl.sim.viewer import HtmlRecorder

    env = UnzipEnv()  # a fresh one: never reset, geom_xmat all zeros
    try:
        rec = HtmlRecorder(env, every=5)
        run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=10, on_tick=rec.on_tick)
        env.reset(seed=0, options={"bag_state": "i"})  # the same state again, as at tick 0
        at_reset = {
            f"/meshcat/zipdpl/{p}": env.data.geom_xpos[i].copy() for i, p in rec.viewer.geoms
        }
        path = rec.save(tmp_path / "t.html")
        rec.close()
    finally:
        env.close()
    cmds = commands(path)
    static = static_transforms(cmds)
    tracks = animation_tracks(cmds)
    assert len(rec.frames) == 3  # the reset, tick 5, tick 10
    for p, pos in at_reset.items():
        m = static[p]
        assert is_rotation(m[:3, :3]), p  # scale 1: not the zero matrix of an unstepped model
        np.testing.assert_allclose(m[:3, 3], pos, atol=1e-9)  # frame 0 is the state after reset
        q = tracks[p][".quaternion"]
        assert len(q) == 3 and np.allclose(np.linalg.norm(q, axis=1), 1.0)
        np.testing.assert_allclose(tracks[p][".position"][0], pos, atol=1e-9)
    # and the animation moves: the hand's geoms are elsewhere at tick 10
    moved = [p for p in at_reset if np.linalg.norm(tracks[p][".position"][-1] - at_reset[p]) > 1e-4]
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


def test_bench_times_the_render_apart():
    r = bench.bench(episodes=1, frames=5)
    assert r["render_ms"] > 0 and r["episode_no_render_s"] > 0
    # without the render the same episode cannot be slower by more than timing noise
    assert r["episode_no_render_s"] < 1.5 * r["episode_s"]
    assert r["real_time_factor"] == 10.0 / r["episode_s"]
