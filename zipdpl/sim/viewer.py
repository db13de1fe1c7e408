"""meshcat mirror of the scene: live from a running episode, or as a static HTML animation.

    from zipdpl.sim import UnzipEnv
    from zipdpl.sim.viewer import MeshcatViewer, record_html
    env = UnzipEnv(); env.reset(seed=0, options={"bag_state": "iii"})
    viewer = MeshcatViewer(env)  # a server on 127.0.0.1; viewer.vis.jupyter_cell() in a notebook
    viewer.update()              # call after every env.step for a live view
    viewer.close()               # stops the server

    # a self-contained HTML file that plays offline:
    record_html(env, policy, "out/episode.html", seed=0, bag_state="iii")

    # or any trial of zipdpl.sim.rollout.run_episode, through its per-tick hook:
    rec = HtmlRecorder(env, every=2)
    run_episode(env, policy, seed=0, bag_state="iii", on_tick=rec.on_tick)
    rec.save("out/episode.html")

Every visible MuJoCo geom (robot, gripper, teeth, slider, puller, table) becomes a meshcat object
whose transform is updated from the simulation; the two cloth panels are triangle meshes. meshcat
animations move transforms and properties, not vertices, so the recorded animation holds one cloth
mesh per frame and toggles its ``visible`` property. Static HTML: meshcat's
``static_html()``, the viewer bundled in; a page test must seek the animation itself
(``viewer.animator.seek(t)``) because it does not advance under headless virtual time.

Servers: the live view's meshcat server listens on 127.0.0.1 only (meshcat's own would listen on
every interface); a recording (``HtmlRecorder``, ``record_html``) starts no server at all, its
scene kept in this process until it is written (zipdpl/sim/meshcat_server.py).
"""

from pathlib import Path

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import mujoco
import numpy as np

from zipdpl.atomic import write_text
from zipdpl.checks import check_int
from zipdpl.sim.env import CONTROL_HZ
from zipdpl.sim.meshcat_server import start_visualizer, static_visualizer, stop_server
from zipdpl.sim.rollout import run_episode

_ROT_Y_TO_Z = tf.rotation_matrix(np.pi / 2, [1, 0, 0])  # meshcat cylinders run along +y


def _color(m, i) -> tuple[int, float]:
    rgba = m.mat_rgba[m.geom_matid[i]] if m.geom_matid[i] >= 0 else m.geom_rgba[i]
    r, gr, b, a = (float(x) for x in rgba)
    return (int(r * 255) << 16) + (int(gr * 255) << 8) + int(b * 255), a


def _pose(pos, mat) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.asarray(mat).reshape(3, 3)
    t[:3, 3] = pos
    return t


class MeshcatViewer:
    """Mirrors ``env``'s MuJoCo scene into a meshcat ``Visualizer``: ``vis``, or a new one whose
    server listens on 127.0.0.1 only (``start_visualizer``)."""

    def __init__(self, env, vis: "meshcat.Visualizer | None" = None):
        self.env = env
        self.vis = vis if vis is not None else start_visualizer()
        self.vis["/Axes"].set_property("visible", False)
        self.vis["/Grid"].set_property("visible", False)
        # Start the view on the task: orbit about the zipper (x 0.55 m, z 0.25 m), from the front
        # right and above. The camera's offset is in meshcat's y-up "rotated" frame.
        self.vis["/Cameras/default"].set_transform(tf.translation_matrix([0.55, 0.0, 0.25]))
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [0.8, 0.5, -0.6])
        m = env.model
        self.geoms = []  # (geom id, meshcat path)
        root = self.vis["zipdpl"]
        root.delete()
        for i in range(m.ngeom):
            if m.geom_group[i] >= 3 or m.geom_rgba[i][3] == 0:
                continue  # taxels (group 3) and hidden geoms are not drawn, as in MuJoCo's renderer
            typ, size = int(m.geom_type[i]), m.geom_size[i]  # int: `in` fails on numpy vs enum
            color, alpha = _color(m, i)
            mat = g.MeshLambertMaterial(color=color, opacity=alpha, transparent=alpha < 1)
            path = f"geom{i}"
            node = root[path]
            if typ == mujoco.mjtGeom.mjGEOM_BOX:
                node["s"].set_object(g.Box(2 * size), mat)
            elif typ == mujoco.mjtGeom.mjGEOM_SPHERE:
                node["s"].set_object(g.Sphere(size[0]), mat)
            elif typ in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
                node["s"].set_object(g.Cylinder(2 * size[1], size[0]), mat)
                node["s"].set_transform(_ROT_Y_TO_Z)
                # meshcat has no capsule primitive: a cylinder and 2 spheres
                if typ == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    for k, z in (("a", size[1]), ("b", -size[1])):
                        node[k].set_object(g.Sphere(size[0]), mat)
                        node[k].set_transform(tf.translation_matrix([0, 0, z]))
            elif typ == mujoco.mjtGeom.mjGEOM_PLANE:
                node["s"].set_object(g.Box([3.0, 3.0, 0.002]), mat)
            else:
                continue
            self.geoms.append((i, path))
        # cloth: triangles of every 2D flex, vertices in the global flexvert numbering
        faces = []
        for f in range(m.nflex):
            if m.flex_dim[f] != 2:
                continue
            adr, num = m.flex_elemdataadr[f], m.flex_elemnum[f]
            elems = m.flex_elem[adr : adr + 3 * num].reshape(num, 3) + m.flex_vertadr[f]
            faces.append(elems)
        self.faces = (
            np.concatenate(faces).astype(np.uint32) if faces else np.zeros((0, 3), np.uint32)
        )
        self.cloth_material = g.MeshLambertMaterial(color=0x33735A, side=2)  # both sides
        if not np.any(env.data.geom_xmat):  # not yet reset or stepped: no poses computed yet
            mujoco.mj_forward(m, env.data)  # (derived quantities only; the state is untouched)
        self.update()

    def _cloth(self) -> g.TriangularMeshGeometry:
        return g.TriangularMeshGeometry(self.env.data.flexvert_xpos.copy(), self.faces)

    def transforms(self):
        d = self.env.data
        return [(p, _pose(d.geom_xpos[i], d.geom_xmat[i])) for i, p in self.geoms]

    def update(self):
        """Copy the current simulation state into the live viewer."""
        root = self.vis["zipdpl"]
        for p, t in self.transforms():
            root[p].set_transform(t)
        root["cloth"].set_object(self._cloth(), self.cloth_material)

    def close(self):
        """Stop meshcat's server subprocess, if it has one (meshcat 0.3.2's ``vis.close()`` is
        broken)."""
        proc = getattr(self.vis.window, "server_proc", None)
        if proc is not None:
            stop_server(proc)


class HtmlRecorder:
    """Collects snapshots of ``env`` and writes them as one self-contained meshcat HTML
    animation; several trials can follow one another in one file.

        rec = HtmlRecorder(env, every=2)         # a frame every 2 ticks: 10 frames per second
        run_episode(env, policy, 0, "i", on_tick=rec.on_tick)
        rec.save("out/episode.html")

    ``snapshot()`` records a frame by hand. Without a ``viewer`` it starts no server: the scene
    is kept in this process until ``save`` writes it.
    """

    def __init__(self, env, every: int = 2, viewer: MeshcatViewer | None = None):
        check_int("every", every, 1, what="(ticks per frame)")
        self.env = env
        self.own = viewer is None
        self.viewer = viewer or MeshcatViewer(env, vis=static_visualizer())
        self.root = self.viewer.vis["zipdpl"]
        self.root["cloth"].delete()
        self.every = every
        self.framerate = max(1, round(CONTROL_HZ / every))
        self.frames: list = []  # (cloth path, transforms)

    def on_tick(self, tick: int, obs, info: dict, action):
        """``run_episode``'s hook: a frame at the reset, every ``every`` ticks and at the end."""
        if tick % self.every == 0 or info.get("done"):
            self.snapshot()

    def snapshot(self):
        """Record the simulation's current state as the next frame."""
        k = len(self.frames)
        name = f"cloth/f{k:04d}"
        self.root[name].set_object(self.viewer._cloth(), self.viewer.cloth_material)
        self.root[name].set_property("visible", k == 0)
        self.frames.append((name, self.viewer.transforms()))

    def save(self, path) -> Path:
        """Write the animation of every frame so far; returns the path."""
        vis, frames = self.viewer.vis, self.frames
        anim = meshcat.animation.Animation(default_framerate=self.framerate)
        for k, (_name, tfs) in enumerate(frames):
            with anim.at_frame(vis, k) as fr:
                for p, t in tfs:
                    fr["zipdpl"][p].set_transform(t)
                for kk in {k - 1, k, k + 1} & set(range(len(frames))):
                    fr["zipdpl"][frames[kk][0]].set_property("visible", "boolean", kk == k)
        # the scene as it stands before the animation plays (and where a page does not play it):
        # the first frame, never the poses of a model that was not yet stepped
        for p, t in frames[0][1] if frames else ():
            self.root[p].set_transform(t)
        vis.set_animation(anim, play=True, repetitions=1)
        return write_text(path, vis.static_html())

    def close(self):
        if self.own:
            self.viewer.close()


def record_html(
    env,
    controller,
    path,
    seed: int = 0,
    bag_state: str = "i",
    every: int = 2,
    max_ticks: int | None = None,
    viewer: MeshcatViewer | None = None,
) -> Path:
    """Run one trial with ``controller`` (an object with ``act(obs)``, e.g. ScriptedExpert(env))
    and write it as a self-contained meshcat HTML animation (one frame every ``every`` ticks) to
    ``path``."""
    rec = HtmlRecorder(env, every=every, viewer=viewer)
    try:
        run_episode(env, controller, seed, bag_state, max_ticks=max_ticks, on_tick=rec.on_tick)
        return rec.save(path)
    finally:
        rec.close()
