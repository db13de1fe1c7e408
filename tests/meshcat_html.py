"""Reading back what a meshcat static HTML file will show: its scene commands, the transform each
node ends up with before the animation plays, and the animation's keyframes; and checking those
against the poses MuJoCo had at each recorded frame."""

import base64
import re

import numpy as np
import umsgpack


def commands(path) -> list[dict]:
    """The scene commands embedded in a meshcat static HTML file, in order."""
    html = open(path).read()
    return [
        umsgpack.unpackb(base64.b64decode(b))
        for b in re.findall(r'data:application/octet-binary;base64,([^"]+)"', html)
    ]


def static_transforms(cmds) -> dict:
    """{path: (4, 4) matrix}: the last ``set_transform`` of each node (what it shows unanimated)."""
    out = {}
    for c in cmds:
        if c["type"] == "set_transform":
            out[c["path"]] = np.array(c["matrix"], float).reshape(4, 4).T  # column-major
    return out


def animation_tracks(cmds) -> dict:
    """{path: {track name: (n, k) array of the keyframes' values}} of the one animation."""
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    return {
        a["path"]: {
            t["name"]: np.array([k["value"] for k in t["keys"]]) for t in a["clip"]["tracks"]
        }
        for a in anim["animations"]
    }


def is_rotation(m, atol=1e-6) -> bool:
    """``m`` (3, 3) is a rotation: orthonormal, determinant +1 (scale 1, no mirror)."""
    return np.allclose(m @ m.T, np.eye(3), atol=atol) and abs(np.linalg.det(m) - 1) < atol


def quaternion_matrix(q) -> np.ndarray:
    """The (3, 3) rotation of a unit quaternion in three.js's order (x, y, z, w), as an animation
    track stores it (meshcat.animation.js_quaternion)."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def geom_poses(env, geoms) -> dict:
    """{meshcat path: (4, 4) pose} of ``geoms`` ((geom id, name) pairs, ``MeshcatViewer.geoms``)
    in ``env``'s current state, read from MuJoCo directly: what a recorded frame must show."""
    d = env.data
    out = {}
    for i, name in geoms:
        t = np.eye(4)
        t[:3, :3] = d.geom_xmat[i].reshape(3, 3)
        t[:3, 3] = d.geom_xpos[i]
        out[f"/meshcat/zipdpl/{name}"] = t
    return out


def assert_frames_show(tracks, static, frames, atol=1e-9):
    """Every frame ``k`` of the animation (its position and quaternion tracks) and the scene
    before it plays (``static``, frame 0) put each node of ``frames[k]`` ({path: (4, 4) pose})
    where MuJoCo had it: the same position, the same rotation (so a rotation of scale 1, not the
    zero matrix of an unstepped model, nor a transposed one)."""
    for p, pose in frames[0].items():
        np.testing.assert_allclose(static[p], pose, atol=atol, err_msg=p)
    for p in frames[0]:
        pos, quat = tracks[p][".position"], tracks[p][".quaternion"]
        assert len(pos) == len(quat) == len(frames), p
        for k, f in enumerate(frames):
            np.testing.assert_allclose(pos[k], f[p][:3, 3], atol=atol, err_msg=f"{p} frame {k}")
            rot = quaternion_matrix(quat[k])
            np.testing.assert_allclose(rot, f[p][:3, :3], atol=atol, err_msg=f"{p} frame {k}")
