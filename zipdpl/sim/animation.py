"""A trial as an animated GIF: what a notebook stores in its outputs, so that a reader who has not
run it (on the web, or before running) still sees the trial.

Not in the paper; plumbing for the notebooks. The meshcat recordings (zipdpl/sim/viewer.py) are
the interactive view, but they live in files under ``out/`` that are not committed. A GIF is
small enough to sit in the notebook itself (its file stays under the 1 MB the tests allow):

    from zipdpl.sim.animation import TrialGif
    gif = TrialGif(env)                                    # every 6th tick, bird's eye + wrist
    run_episode(env, policy, seed, "iii", on_tick=gif.on_tick)
    gif.show()                                             # IPython's Image, format "gif"

Each frame puts the bird's-eye view (``UnzipEnv.render_view("birdseye")``) beside the 64 x 64
wrist image that the model sees (scaled to the same height, nearest pixel), and writes the time,
the progress and the fingertips' load below them. The GIF plays at the trial's own pace
(``every`` ticks of 50 ms per frame) and loops; its palette is the frames' own (Pillow's
median-cut palette, 128 colours).
"""

import io

import numpy as np

from zipdpl.checks import check_int

TICK_S = 0.05  # one control tick: 20 Hz


class TrialGif:
    """An ``on_tick`` hook (``zipdpl.sim.rollout.run_episode``) that keeps every ``every``-th
    tick's frame (and the trial's last) and writes them as an animated GIF."""

    def __init__(self, env, every: int = 6, size: int = 112, wrist: bool = True, label: str = ""):
        """``size``: the height (and the bird's-eye view's width) of a frame in pixels;
        ``wrist``: put the wrist camera's image beside it; ``label``: a line of text on every
        frame (e.g. the model's name)."""
        self.env = env
        self.every = check_int("every", every, 1)
        self.size = check_int("size", size, 32)
        self.wrist = bool(wrist)
        self.label = str(label)
        self.frames: list[np.ndarray] = []  # (H, W, 3) uint8 each
        self.ticks: list[int] = []  # the tick of each frame
        self.texts: list[str] = []  # the line written under each frame

    def on_tick(self, tick: int, obs, info: dict, action) -> None:
        if tick % self.every and not info.get("done"):
            return
        view = self.env.render_view("birdseye", self.size)  # (S, S, 3)
        parts = [view]
        if self.wrist:  # the model's 64 x 64 view, scaled to the same height (nearest pixel)
            idx = np.arange(self.size) * obs["image"].shape[0] // self.size  # (S,) source rows
            parts.append(obs["image"][idx][:, idx])  # (S, S, 3)
        self.frames.append(np.concatenate(parts, axis=1))
        self.ticks.append(tick)
        load = info.get("load", 0.0)
        self.texts.append(f"{tick * TICK_S:4.1f} s  progress {info['progress']:.2f}  {load:4.1f} N")

    def images(self) -> list:
        """The frames as Pillow images, each with its line of text (and the label) below."""
        from PIL import Image, ImageDraw

        if not self.frames:
            raise ValueError("no frames: run a trial with on_tick=gif.on_tick first")
        images = []
        for frame, text in zip(self.frames, self.texts, strict=True):
            h, w, _ = frame.shape
            canvas = Image.new("RGB", (w, h + 26), "white")
            canvas.paste(Image.fromarray(frame), (0, 0))
            draw = ImageDraw.Draw(canvas)
            draw.text((4, h + 1), text, fill="black")
            if self.label:
                draw.text((4, h + 13), self.label, fill="black")
            images.append(canvas)
        return images

    def gif(self) -> bytes:
        """The frames as an animated GIF (bytes), one frame per ``every`` ticks of real time."""
        return _write_gif(self.images(), self.every)

    def show(self):
        """The GIF as an IPython ``Image`` (a notebook cell's output keeps it: image/gif)."""
        from IPython.display import Image as IPImage

        return IPImage(data=self.gif(), format="gif")


def beside(*gifs: TrialGif):
    """Trials side by side in one animated GIF (an IPython ``Image``), e.g. two models in the same
    bag: frame i of each, a trial that ended earlier holding its last frame. The trials must keep
    the same ticks (``every``)."""
    from IPython.display import Image as IPImage
    from PIL import Image

    if not gifs or len({g.every for g in gifs}) != 1:
        raise ValueError("gifs: expected one or more TrialGif with the same `every`")
    parts = [g.images() for g in gifs]
    n = max(len(p) for p in parts)
    width = sum(p[0].width for p in parts)
    height = max(p[0].height for p in parts)
    frames = []
    for i in range(n):
        canvas = Image.new("RGB", (width, height), "white")
        x = 0
        for p in parts:
            canvas.paste(p[min(i, len(p) - 1)], (x, 0))
            x += p[0].width
        frames.append(canvas)
    return IPImage(data=_write_gif(frames, gifs[0].every), format="gif")


def _write_gif(images: list, every: int) -> bytes:
    """Pillow images -> an animated GIF that loops, ``every`` ticks of 50 ms per frame."""
    from PIL import Image

    frames = [im.quantize(colors=128, method=Image.Quantize.MEDIANCUT) for im in images]
    buf = io.BytesIO()
    ms = int(round(1000 * every * TICK_S))
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=ms, loop=0)
    return buf.getvalue()
