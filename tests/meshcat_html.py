"""Reading back what a meshcat static HTML file will show: its scene commands, the transform each
node ends up with before the animation plays, and the animation's keyframes."""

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
