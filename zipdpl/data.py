"""Demonstration files: one compressed ``.npz`` per demo, written atomically and validated on load.

    from zipdpl.data import save_demo, load_demo
    save_demo("data/demos/demo_000.npz", image=..., tactile=..., joints=..., bag_state="ii", ...)
    demo = load_demo("data/demos/demo_000.npz")   # dict of arrays and scalars

A demo holds T ticks (T = 200: 10 s at 20 Hz, the paper's sequences) of

- ``image``    (T, 64, 64, 3) uint8, wrist camera
- ``tactile``  (T, 2, 4, 4, 3) float32, N: finger, row, column, (normal, shear_1, shear_2)
- ``joints``   (T, 8) float32: 7 arm angles (rad), gripper opening (m)
- ``action``   (T, 8) float32: the joint targets sent at each tick (after the last tick: repeated)
- ``load``     (T,) float32, N; ``progress`` (T,) float32
- scalars: ``bag_state`` (str), ``seed`` (int), ``success`` (bool), ``final_progress`` (float),
  ``scene_version`` (str)

Writing goes to a temporary file in the same folder, then ``os.replace``: an interrupted run leaves
no half-written demo. Loading never unpickles (``allow_pickle=False``) and checks every field's
shape and dtype; a truncated, foreign or malformed file raises ``ValueError`` naming the file and
the field.
"""

import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

#: field -> (shape with None for the time axis, dtype kind); the time axis must agree across fields
ARRAY_FIELDS = {
    "image": ((None, 64, 64, 3), np.uint8),
    "tactile": ((None, 2, 4, 4, 3), np.float32),
    "joints": ((None, 8), np.float32),
    "action": ((None, 8), np.float32),
    "load": ((None,), np.float32),
    "progress": ((None,), np.float32),
}
SCALAR_FIELDS = {
    "bag_state": str,
    "seed": int,
    "success": bool,
    "final_progress": float,
    "scene_version": str,
}


def save_demo(path, **fields) -> Path:
    """Write one demo to ``path`` (compressed .npz) atomically; fields: see the module docstring."""
    path = Path(path)
    _check(fields, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v) for k, v in fields.items()}
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp.npz", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_demo(path) -> dict:
    """Read and validate one demo: a dict of arrays (and Python scalars for the scalar fields)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such demo file")
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise ValueError(
            f"{path}: not a readable demo .npz (truncated or foreign file): {e}"
        ) from None
    for k, typ in SCALAR_FIELDS.items():
        if k in out:
            if out[k].shape != ():
                raise ValueError(
                    f"{path}: field {k!r} should be a scalar, has shape {out[k].shape}"
                )
            out[k] = typ(out[k].item())
    _check(out, path)
    return out


def _check(fields: dict, path: Path):
    missing = [k for k in (*ARRAY_FIELDS, *SCALAR_FIELDS) if k not in fields]
    if missing:
        raise ValueError(f"{path}: missing field(s) {missing}")
    t = None
    for k, (shape, dtype) in ARRAY_FIELDS.items():
        a = np.asarray(fields[k])
        if a.dtype != dtype:
            raise ValueError(f"{path}: field {k!r} has dtype {a.dtype}, expected {np.dtype(dtype)}")
        if a.ndim != len(shape) or any(
            s is not None and s != n for s, n in zip(shape, a.shape, strict=True)
        ):
            want = "(T, " + ", ".join(str(s) for s in shape[1:]) + ")" if len(shape) > 1 else "(T,)"
            raise ValueError(f"{path}: field {k!r} has shape {a.shape}, expected {want}")
        if t is None:
            t = a.shape[0]
        elif a.shape[0] != t:
            raise ValueError(f"{path}: field {k!r} has {a.shape[0]} ticks, 'image' has {t}")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: field {k!r} contains NaN or inf")
    if t == 0:
        raise ValueError(f"{path}: demo has no ticks")
    if fields["bag_state"] not in ("i", "ii", "iii"):
        raise ValueError(
            f"{path}: field 'bag_state' is {fields['bag_state']!r}, not one of i, ii, iii"
        )
