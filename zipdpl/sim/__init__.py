"""zipdpl.sim: the MuJoCo simulation of the paper's unzipping task (Sec. IV, Experiments).

A KUKA iiwa 14 with a two-finger gripper and 4x4 tactile pads holds the puller of a zipper on a
cloth bag; the policy outputs 8 joint targets at 20 Hz for 10 s. See docs/simulation.md::

    from zipdpl.sim import UnzipEnv, BAG_STATES
    env = UnzipEnv()
    obs, info = env.reset(seed=0, options={"bag_state": "ii"})

Modules: ``env`` (UnzipEnv), ``zipper`` (teeth path and resistance law), ``tactile`` (pad readout),
``bag_states`` (the three initial bag states, randomised per seed), ``ik``, ``expert``
(ScriptedExpert), ``collect`` (demonstrations), ``viewer`` (meshcat; its servers in
``meshcat_server``), ``bench``, ``report``.
"""

import os

# Offscreen rendering without a screen: EGL (Mesa's software EGL on a CPU-only machine). Must be set
# before mujoco is first imported; a user's own choice (e.g. osmesa) wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from zipdpl.sim.bag_states import BAG_STATES  # noqa: E402
from zipdpl.sim.env import UnzipEnv  # noqa: E402

__all__ = ["BAG_STATES", "UnzipEnv"]
