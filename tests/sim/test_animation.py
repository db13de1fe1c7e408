"""The trial GIF (zipdpl/sim/animation.py): the frames are the ticks it says, each the bird's-eye
view beside the wrist image, at the trial's pace; it decodes as an animated GIF."""

import io

import numpy as np
import pytest

from zipdpl.sim.animation import TrialGif
from zipdpl.sim.expert import ScriptedExpert
from zipdpl.sim.rollout import run_episode


def test_a_short_trial_as_a_gif(env):
    from PIL import Image

    views, wrists = {}, {}

    def keep(tick, obs, info, action):  # what the GIF should show, taken independently
        views[tick] = env.render_view("birdseye", 112)
        wrists[tick] = obs["image"].copy()

    gif = TrialGif(env, every=6, size=112, label="expert")

    def both(*a):
        keep(*a)
        gif.on_tick(*a)

    run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=13, on_tick=both)
    assert gif.ticks == [0, 6, 12, 13]  # every 6th tick, and the last
    data = gif.gif()
    im = Image.open(io.BytesIO(data))
    assert im.format == "GIF" and im.n_frames == 4 and im.size == (224, 112 + 26)
    assert im.info["duration"] == 300 and im.info["loop"] == 0  # 6 ticks of 50 ms, looping
    for i, tick in enumerate(gif.ticks):
        im.seek(i)
        rgb = np.asarray(im.convert("RGB"), np.float64)
        rows = np.arange(112) * 64 // 112  # nearest pixel, 64 -> 112
        wrist = wrists[tick][rows][:, rows].astype(np.float64)
        # 128 colours: within a few grey levels on average of the frames themselves
        assert np.abs(rgb[:112, :112] - views[tick]).mean() < 6, tick
        assert np.abs(rgb[:112, 112:] - wrist).mean() < 6, tick
        assert np.abs(rgb[:112, 112:] - views[tick]).mean() > 20  # the two views differ
    assert len(data) < 60_000  # four frames: small
    assert "progress" in gif.texts[0] and gif.show().format == "gif"


def test_no_frames_is_refused(env):
    with pytest.raises(ValueError, match="no frames"):
        TrialGif(env).gif()
    with pytest.raises(ValueError, match="every"):
        TrialGif(env, every=0)


def test_two_trials_side_by_side(env):
    from PIL import Image

    gifs = []
    for ticks in (7, 13):  # the first trial ends earlier and holds its last frame
        g = TrialGif(env, every=6, size=64, wrist=False)
        run_episode(env, ScriptedExpert(env), 0, "i", max_ticks=ticks, on_tick=g.on_tick)
        gifs.append(g)
    assert [g.ticks for g in gifs] == [[0, 6, 7], [0, 6, 12, 13]]
    from zipdpl.sim.animation import beside

    im = Image.open(io.BytesIO(beside(*gifs).data))
    assert im.n_frames == 4 and im.size == (128, 64 + 26)
    im.seek(3)
    last = np.asarray(im.convert("RGB"), np.float64)
    held = np.asarray(gifs[0].images()[-1], np.float64)  # the first trial's last frame
    assert np.abs(last[:, :64] - held).mean() < 6
    with pytest.raises(ValueError, match="same `every`"):
        beside(gifs[0], TrialGif(env, every=3))
