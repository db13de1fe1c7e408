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
- optional, ``joints_target`` (T, 8) float32: the joints the model is trained to predict at each
  tick (entry t + 1 is the label of the prediction made at t). Absent, the label is ``joints``
  itself, the next measured joints (the paper's next-step prediction). Blended rollouts and
  noisy demonstrations (zipdpl/research/blend.py, dart.py) store the scripted expert's plan there.
- scalars: ``bag_state`` (str), ``seed`` (int), ``success`` (bool), ``final_progress`` (float),
  ``scene_version`` (str)

Writing goes to a hidden temporary file in the same folder, then ``os.replace``
(zipdpl/atomic.py): an interrupted run leaves no half-written demo, and ``find_demos`` skips and
reports a temporary file that a killed run left behind. Loading never unpickles
(``allow_pickle=False``), reads each field's header before its data (a header that claims more
than the file holds is refused before any memory is taken) and checks every field's shape and
dtype and every scalar's type; a truncated, foreign or malformed file raises ``ValueError``
naming the file and the field.
"""

import sys
import zipfile
from pathlib import Path

import numpy as np

from zipdpl.atomic import atomic_path, is_temporary

#: field -> (shape with None for the time axis, dtype kind); the time axis must agree across fields
ARRAY_FIELDS = {
    "image": ((None, 64, 64, 3), np.uint8),
    "tactile": ((None, 2, 4, 4, 3), np.float32),
    "joints": ((None, 8), np.float32),
    "action": ((None, 8), np.float32),
    "load": ((None,), np.float32),
    "progress": ((None,), np.float32),
}
#: fields a demo may hold; when present they are checked like ``ARRAY_FIELDS``
OPTIONAL_ARRAY_FIELDS = {"joints_target": ((None, 8), np.float32)}
SCALAR_FIELDS = {
    "bag_state": str,
    "seed": int,
    "success": bool,
    "final_progress": float,
    "scene_version": str,
}
#: the numpy dtype kinds each scalar type may be stored as (a bool is not read from a string)
_SCALAR_KINDS = {str: ("U", "a string"), int: ("iu", "an integer"), bool: ("b", "a bool")}
_SCALAR_KINDS[float] = ("iuf", "a number")
JOINT_RANGE = (
    np.append(-np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]), 0.0),
    np.append(np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]), 0.085),
)
"""(lo, hi), (8,) each: the range of the 7 arm joints (rad: the iiwa 14's limits, as in
sim/iiwa14_gripper.xml) and of the gripper opening (m: the 2F-85's stroke), which the simulator
clips its targets to; a demo's joints, commands and labels lie within it (``JOINT_SLACK``)."""
JOINT_SLACK = 0.05
"""rad (m for the gripper): how far beyond ``JOINT_RANGE`` a demo's joints may read (the limits
are soft constraints; the simulator's observation space leaves the same margin)."""
JOINT_NAMES = (*(f"joint{i}" for i in range(1, 8)), "gripper")
MAX_TICKS = 10_000
"""Most ticks a demo may hold (500 s at 20 Hz; the paper's are 200): a bound on the memory a file
can ask for (its images: 123 MB) whatever its headers claim."""


def save_demo(path, **fields) -> Path:
    """Write one demo to ``path`` (compressed .npz) atomically; fields: see the module docstring."""
    path = Path(path)
    _check(fields, path)
    arrays = {k: np.asarray(v) for k, v in fields.items()}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # a file object: no ".npz" appended
        np.savez_compressed(f, **arrays)
    return path


def load_demo(path) -> dict:
    """Read and validate one demo: a dict of arrays (and Python scalars for the scalar fields)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such demo file")
    try:
        _check_headers(path)
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        if str(e).startswith(f"{path}:"):
            raise
        raise ValueError(
            f"{path}: not a readable demo .npz (truncated or foreign file): {e}"
        ) from None
    for k in SCALAR_FIELDS:
        if k in out:
            out[k] = _scalar(path, k, out[k])
    _check(out, path)
    return out


def _check_headers(path: Path):
    """Read the header of every array in the .npz and refuse, before its data is read, one that
    claims more bytes than the file holds for it, or more than ``MAX_TICKS`` ticks."""
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            key = info.filename.removesuffix(".npy")
            with zf.open(info) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise ValueError(f"{path}: field {key!r} has .npy format {version}")
                header = f.tell()
            if key in ARRAY_FIELDS or key in OPTIONAL_ARRAY_FIELDS:
                if shape and shape[0] > MAX_TICKS:
                    raise ValueError(
                        f"{path}: field {key!r} claims shape {shape}: more than {MAX_TICKS} ticks"
                    )
            size = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
            if dtype.hasobject or size != info.file_size - header:
                raise ValueError(
                    f"{path}: field {key!r} claims shape {shape} of {dtype} ({size:,} bytes), "
                    f"but the file holds {info.file_size - header:,} bytes for it: corrupted"
                )


def _scalar(path: Path, key: str, a: np.ndarray):
    """A scalar field as its Python type (``SCALAR_FIELDS``), refused where it is stored as
    another kind of value: "False" (a string) is not a bool, "abc" not a seed."""
    typ = SCALAR_FIELDS[key]
    kinds, expected = _SCALAR_KINDS[typ]
    if a.shape != ():
        raise ValueError(f"{path}: field {key!r} should be a scalar, has shape {a.shape}")
    if a.dtype.kind not in kinds:
        raise ValueError(f"{path}: field {key!r} should be {expected}, got {a.dtype} {a.item()!r}")
    return typ(a.item())


def _check(fields: dict, path: Path):
    missing = [k for k in (*ARRAY_FIELDS, *SCALAR_FIELDS) if k not in fields]
    if missing:
        raise ValueError(f"{path}: missing field(s) {missing}")
    for k in SCALAR_FIELDS:
        _scalar(path, k, np.asarray(fields[k]))
    t = None
    present = {k: v for k, v in OPTIONAL_ARRAY_FIELDS.items() if k in fields}
    for k, (shape, dtype) in {**ARRAY_FIELDS, **present}.items():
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


# ---- training data: demos as scaled torch tensors --------------------------------------------
# Plumbing around the paper's "the input data was scaled to [0, 1.0]" (Sec. IV-C).

import torch  # noqa: E402  (kept below the demo-file functions, which need only numpy)

#: what each scaled modality is, for error messages and docs
MIN_RANGE = {"joints": 1e-3, "tactile": 1e-2}
"""Smallest range a channel is given (rad or m for joints, N for tactility): a channel that barely
moves in the demos (the gripper, closed on the puller all along) maps to about 0.5 instead of
dividing by a near-zero range."""
TACTILE_QUANTILE = 0.001
"""Tactile bounds span the training set's 0.1 % .. 99.9 % quantiles of each channel, not its
min..max: single-taxel spikes of up to 19 N in about 0.1 % of the readings would otherwise
squeeze the usual 0-4 N into a fifth of the range. Readings beyond are clipped to [0, 1]."""
MARGIN = 0.1
"""The demos' range of each channel maps to [MARGIN, 1 - MARGIN] = [0.1, 0.9], not to [0, 1]: closed
loop, the robot may go slightly beyond the demos, and sigmoid outputs cannot reach 0 or 1."""


COLLECTING = "COLLECTING"
"""The file that ``collect`` keeps in its folder while it runs (zipdpl/sim/collect.py): a folder
that holds it is an interrupted collect, not a set of demos to train on."""


def demo_files(folder) -> tuple[list[Path], list[Path]]:
    """(demo files, stale temporary files) in ``folder``, each sorted: ``*.npz`` apart from what
    an interrupted atomic write left behind (zipdpl/atomic.py)."""
    found = sorted(Path(folder).glob("*.npz"))
    stale = sorted(p for p in Path(folder).glob("*.tmp*") if is_temporary(p))
    return [f for f in found if not is_temporary(f)], stale


def find_demos(folder) -> list[Path]:
    """The demo files (``*.npz``) in ``folder``, sorted; a clear error if missing or empty.
    Temporary files that an interrupted write left behind are skipped, with a line on stderr
    that names them."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(
            f"{folder}: no such folder of demos (make one with: python -m zipdpl collect "
            f"--out {folder})"
        )
    files, stale = demo_files(folder)
    if stale:
        names = ", ".join(p.name for p in stale[:3]) + (" ..." if len(stale) > 3 else "")
        print(
            f"{folder}: skipped {len(stale)} stale temporary file(s) of an interrupted write "
            f"({names}); they are not demos and can be deleted",
            file=sys.stderr,
        )
    if not files:
        raise ValueError(
            f"{folder}: no demo files (*.npz) in this folder; record some with: python -m zipdpl "
            f"collect --out {folder}"
        )
    if (folder / COLLECTING).exists():
        raise ValueError(
            f"{folder}: an interrupted collect ({len(files)} demos of "
            f"{(folder / COLLECTING).read_text().strip()}): continue it with the same collect "
            "command (it keeps these), then train"
        )
    return files


def split_demos(files, val: int, seed: int = 0) -> tuple[list[Path], list[Path]]:
    """Split demo files into (train, validation) by demo: ``val`` demos held out, taken in turn
    from each bag state (so that 3 holds out one per state), chosen by ``seed``."""
    files = [Path(f) for f in files]
    if isinstance(val, bool) or not isinstance(val, int) or val < 0 or val >= len(files):
        raise ValueError(
            f"val: expected an integer from 0 to {len(files) - 1} (there are {len(files)} demos), "
            f"got {val!r}"
        )
    by_state: dict[str, list[Path]] = {}
    for f in files:
        by_state.setdefault(load_demo(f)["bag_state"], []).append(f)
    g = np.random.default_rng(seed)
    pools = {s: [fs[i] for i in g.permutation(len(fs))] for s, fs in sorted(by_state.items())}
    held: list[Path] = []
    while len(held) < val:
        for s in sorted(pools):
            if pools[s] and len(held) < val:
                held.append(pools[s].pop())
    train = [f for f in files if f not in held]
    return train, sorted(held)


class Bounds:
    """Per-channel bounds for scaling to [0, 1]: ``lo`` maps to 0, ``hi`` to 1.

    ``joints`` (8,) per joint; ``tactile`` (6,) per sensor channel (finger x axis: normal and the
    two shears of each finger), shared by the 16 taxels of a finger. Images are uint8 and scale by
    1/255. Made from the training set by ``Bounds.fit`` and stored in every checkpoint.
    """

    def __init__(self, joints_lo, joints_hi, tactile_lo, tactile_hi):
        self.joints_lo = torch.as_tensor(joints_lo, dtype=torch.float32)
        self.joints_hi = torch.as_tensor(joints_hi, dtype=torch.float32)
        self.tactile_lo = torch.as_tensor(tactile_lo, dtype=torch.float32)
        self.tactile_hi = torch.as_tensor(tactile_hi, dtype=torch.float32)
        for name, shape in (("joints", (8,)), ("tactile", (6,))):
            lo, hi = getattr(self, f"{name}_lo"), getattr(self, f"{name}_hi")
            if lo.shape != shape or hi.shape != shape:
                raise ValueError(
                    f"bounds: {name} bounds must have shape {shape}, got {tuple(lo.shape)} and "
                    f"{tuple(hi.shape)}"
                )
            if not (torch.isfinite(lo).all() and torch.isfinite(hi).all() and (hi > lo).all()):
                raise ValueError(f"bounds: {name} bounds must be finite with hi > lo")

    @classmethod
    def fit(cls, demos: list[dict]) -> "Bounds":
        """Bounds from demos: each channel's range (min..max for joints, the 0.1 % .. 99.9 %
        quantiles for tactility) widened so that it maps to [0.1, 0.9], with at least
        ``MIN_RANGE`` of range (see the module constants)."""
        joints = np.concatenate([d["joints"] for d in demos])  # (N, 8)
        tactile = np.concatenate([d["tactile"] for d in demos])  # (N, 2, 4, 4, 3)
        tactile = tactile.transpose(0, 1, 4, 2, 3).reshape(len(tactile), 6, -1)  # (N, 6, 16)
        out = []
        tactile = tactile.transpose(1, 0, 2).reshape(6, -1)  # (6, N * 16)
        for name, x in (("joints", joints.T), ("tactile", tactile)):  # (channels, samples)
            x = x.astype(np.float64)
            q = TACTILE_QUANTILE if name == "tactile" else 0.0
            lo, hi = np.quantile(x, q, axis=1), np.quantile(x, 1 - q, axis=1)
            mid, half = (lo + hi) / 2, np.maximum(hi - lo, MIN_RANGE[name]) / 2
            half = half / (1 - 2 * MARGIN)  # the demos' range -> [MARGIN, 1 - MARGIN]
            out += [mid - half, mid + half]
        return cls(*out)

    def to_dict(self) -> dict:
        """Plain tensors, for a checkpoint (loadable with ``torch.load(weights_only=True)``)."""
        return {k: getattr(self, k).clone() for k in _BOUND_KEYS}

    @classmethod
    def from_dict(cls, d: dict) -> "Bounds":
        missing = [k for k in _BOUND_KEYS if k not in d]
        if missing:
            raise ValueError(f"bounds: missing {missing}")
        return cls(*(d[k] for k in _BOUND_KEYS))

    # ---- scaling: raw sensor units <-> [0, 1] --------------------------------------------------
    def scale_image(self, image) -> torch.Tensor:
        """uint8 (..., H, W, 3) -> float (..., 3, H, W) in [0, 1]."""
        x = torch.as_tensor(np.asarray(image))
        if x.dtype != torch.uint8 or x.shape[-1] != 3:
            raise ValueError(
                f"image: expected uint8 (..., H, W, 3), got {x.dtype} {tuple(x.shape)}"
            )
        return x.movedim(-1, -3).float() / 255.0

    def scale_joints(self, joints, clip: bool = False) -> torch.Tensor:
        """Joints (..., 8) in rad / m -> [0, 1] (the demos' range -> [0.1, 0.9])."""
        x = torch.as_tensor(np.asarray(joints, dtype=np.float32))
        if x.shape[-1:] != (8,):
            raise ValueError(f"joints: expected shape (..., 8), got {tuple(x.shape)}")
        y = (x - self.joints_lo) / (self.joints_hi - self.joints_lo)
        return y.clamp(0, 1) if clip else y

    def unscale_joints(self, joints) -> torch.Tensor:
        """[0, 1] -> joints in rad / m: the inverse of ``scale_joints``."""
        return joints * (self.joints_hi - self.joints_lo) + self.joints_lo

    def scale_tactile(self, tactile, clip: bool = False) -> torch.Tensor:
        """Readings (..., 2, 4, 4, 3) in N -> (..., 6, 4, 4) in [0, 1] (channel finger*3+axis)."""
        x = torch.as_tensor(np.asarray(tactile, dtype=np.float32))
        if x.shape[-4:] != (2, 4, 4, 3):
            raise ValueError(f"tactile: expected shape (..., 2, 4, 4, 3), got {tuple(x.shape)}")
        x = x.movedim(-1, -3).reshape(*x.shape[:-4], 6, 4, 4)  # (..., 6, 4, 4)
        lo, hi = self.tactile_lo[:, None, None], self.tactile_hi[:, None, None]
        y = (x - lo) / (hi - lo)
        return y.clamp(0, 1) if clip else y

    def unscale_tactile(self, tactile) -> torch.Tensor:
        """(..., 6, 4, 4) in [0, 1] -> readings (..., 2, 4, 4, 3) in N: the inverse."""
        lo, hi = self.tactile_lo[:, None, None], self.tactile_hi[:, None, None]
        x = tactile * (hi - lo) + lo
        return x.reshape(*x.shape[:-3], 2, 3, 4, 4).movedim(-3, -1)


_BOUND_KEYS = ("joints_lo", "joints_hi", "tactile_lo", "tactile_hi")

LABELS = ("next_joints", "commands")
"""What the joint predictions learn (``TrainConfig.labels``): "next_joints", the joints measured
at t + 1 (the paper's next-step prediction), or "commands", the arm targets the expert sent at t
(its gripper: the measured opening, as its command is always "shut")."""


def motion_ticks(demo: dict) -> int:
    """The ticks of a demo up to and including its last real frame: the length before the final
    frame is held (a demo padded after an early success repeats its last frame exactly; one that
    ran to the end has none repeated and counts all its ticks)."""
    j, image = demo["joints"], demo["image"]
    t = len(j)
    while t > 1 and np.array_equal(j[t - 2], j[-1]) and np.array_equal(image[t - 2], image[-1]):
        t -= 1
    return t


def demo_labels(demo: dict, labels: str = "next_joints") -> np.ndarray:
    """The labels of one demo's joint predictions, (T, 8) rad / m, entry t + 1 for the prediction
    made at t (entry 0 labels nothing: it is the first joints). A demo's own ``joints_target``
    wins (blended rollouts, noisy demos: the expert's plan); else ``labels``: "next_joints" is
    ``joints`` itself, "commands" puts the arm's command of tick t at entry t + 1. A robot whose
    servos lag its commands moves less per tick than it was told; a model that learns the
    measured next angles and sends them as commands falls that much short every tick, one that
    learns the commands does not (docs/training.md)."""
    if "joints_target" in demo:
        return np.asarray(demo["joints_target"], np.float32)
    y = np.array(demo["joints"], np.float32)
    if labels == "commands":
        y[1:, :7] = demo["action"][:-1, :7]
    return y


def check_trainable(path, demo: dict):
    """Refuse a demo (``load_demo``'s dict, read from ``path``) that would teach the model
    something wrong without a word: a failed one (``success`` False) that holds no labels of its
    own (a blended rollout's ``joints_target``, the expert's corrections, makes even a timed-out
    rollout a lesson), joints, commands or labels beyond the joints' range (``JOINT_RANGE``), or
    fewer than 2 ticks (a prediction of t + 1 needs a t + 1)."""
    if not demo["success"] and "joints_target" not in demo:
        raise ValueError(
            f"{path}: a failed demo (success False, progress {demo['final_progress']:.2f}): "
            "training on it would teach the failure; expected successful demos only (python -m "
            "zipdpl collect keeps only those)"
        )
    lo, hi = JOINT_RANGE[0] - JOINT_SLACK, JOINT_RANGE[1] + JOINT_SLACK
    for k in ("joints", "action", "joints_target"):
        if k not in demo:
            continue
        x = demo[k]
        out = (x < lo) | (x > hi)  # (T, 8)
        if out.any():
            t, j = (int(i[0]) for i in np.nonzero(out))
            raise ValueError(
                f"{path}: field {k!r} holds {float(x[t, j]):.4g} for {JOINT_NAMES[j]} at tick "
                f"{t}, beyond its range [{lo[j]:.4g}, {hi[j]:.4g}] ({'m' if j == 7 else 'rad'}): "
                "not a motion of the robot"
            )
    ticks = len(demo["joints"])
    if ticks < 2:
        raise ValueError(
            f"{path}: a demo of {ticks} tick{'' if ticks == 1 else 's'}; expected at least 2 "
            "ticks (the model learns to predict tick t + 1 from tick t)"
        )


class DemoDataset(torch.utils.data.Dataset):
    """Demo sequences scaled to [0, 1], for training: ``dataset[i]`` is a dict of
    ``image`` (T, 3, 64, 64), ``tactile`` (T, 6, 4, 4) and ``joints`` (T, 8), float32.

    ``bounds`` default to ``Bounds.fit`` on these demos (the training set); pass the training
    set's bounds to a validation set. ``batch(indices)`` stacks several sequences at once (what the
    trainer uses; images stay uint8 in memory until then: 36 demos take 88 MB).
    """

    def __init__(
        self,
        files,
        bounds: Bounds | None = None,
        labels: str = "next_joints",
        allow_other_scene: bool = False,
    ):
        """``allow_other_scene=True``: train on demos recorded on another scene version than
        the simulator's (``zipdpl.sim.env.SCENE_VERSION``) on purpose; refused otherwise, as
        are demos of mixed versions, failed demos and joints beyond their range
        (``check_trainable``)."""
        if labels not in LABELS:
            raise ValueError(f"labels: expected one of {LABELS}, got {labels!r}")
        self.files = [Path(f) for f in files]
        if not self.files:
            raise ValueError("DemoDataset: no demo files given")
        demos = [load_demo(f) for f in self.files]
        first = demos[0]
        for f, d in zip(self.files, demos, strict=True):
            check_trainable(f, d)
        for f, d in zip(self.files[1:], demos[1:], strict=True):
            for k in ("image", "tactile", "joints"):
                if d[k].shape != first[k].shape:
                    raise ValueError(
                        f"{f}: field {k!r} has shape {d[k].shape}, but {self.files[0].name} has "
                        f"{first[k].shape}: all demos must have the same length and sizes"
                    )
            if d["scene_version"] != first["scene_version"]:
                raise ValueError(
                    f"{f}: recorded with scene version {d['scene_version']!r}, "
                    f"{self.files[0].name} with {first['scene_version']!r}: re-collect the demos"
                )
        from zipdpl.sim.env import SCENE_VERSION  # here: the demo-file functions need no MuJoCo

        if first["scene_version"] != SCENE_VERSION and not allow_other_scene:
            raise ValueError(
                f"{self.files[0]}: the simulator is scene version {SCENE_VERSION!r}, and this "
                f"demo (like the others) holds scene version {first['scene_version']!r}: "
                "recorded on another simulator, it would teach motions this one does not "
                "reward. Re-collect the demos (python -m zipdpl collect), or pass "
                "allow_other_scene=True to train on them on purpose"
            )
        self.bounds = bounds if bounds is not None else Bounds.fit(demos)
        self.bag_states = [d["bag_state"] for d in demos]
        self.seeds = [d["seed"] for d in demos]
        self.scene_version = first["scene_version"]
        self._image = torch.from_numpy(np.stack([d["image"] for d in demos]))  # (N,T,H,W,3) u8
        self._tactile = self.bounds.scale_tactile(np.stack([d["tactile"] for d in demos]))
        self._joints = self.bounds.scale_joints(np.stack([d["joints"] for d in demos]))
        # the labels of the joint predictions (entry t + 1: the label of the prediction made
        # at t): a demo's own (blended rollouts, noisy demos), else ``labels``'
        targets = [demo_labels(d, labels) for d in demos]  # (T, 8) each, rad / m
        self.has_joints_target = labels == "commands" or any("joints_target" in d for d in demos)
        if self.has_joints_target:
            self._joints_target = self.bounds.scale_joints(np.stack(targets))
        # what the demos commanded beyond the labels: the mean of action_t - label_{t+1}, per
        # joint (rad, m), added to the policy's targets. With the next joints as labels it is ~0
        # for the stiff arm servos and about -0.7 mm for the gripper, commanded shut (0) while
        # its fingers stop on the puller; with the commands as labels, 0 for the arm.
        gaps = np.concatenate(
            [d["action"][:-1] - y[1:] for d, y in zip(demos, targets, strict=True)]
        )
        self.command_offset = torch.from_numpy(gaps.mean(axis=0).astype(np.float32))  # (8,)
        # where each demo's motion ends: a demo that opened the bag early holds its final frame
        # to the 200th tick (zipdpl/sim/collect.py); those held ticks teach only "stand still"
        self.motion_ticks = [motion_ticks(d) for d in demos]

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> dict:
        return {k: v[0] for k, v in self.batch([i]).items()}

    def to(self, device) -> "DemoDataset":
        """Keep the demos on ``device`` (a GPU's memory): ``batch`` then cuts, converts and
        scales there, and no frames cross from the CPU per batch (the trainer on a GPU; 36 demos
        take 88 MB as uint8). Returns this dataset."""
        for name in ("_image", "_tactile", "_joints", "_joints_target"):
            if hasattr(self, name):
                setattr(self, name, getattr(self, name).to(device))
        return self

    @property
    def device(self) -> torch.device:
        """Where the demos are kept (``to``): the CPU unless moved."""
        return self._image.device

    def batch(self, indices, starts=None, length: int | None = None) -> dict:
        """Sequences ``indices`` stacked: image (B, T, 3, H, W), tactile (B, T, 6, 4, 4), joints
        (B, T, 8), all float32 in [0, 1] (tactile and joints of a validation set may stray beyond
        it slightly; they are clipped). Where the demos carry their own labels (``joints_target``,
        blended rollouts), ``joints_target`` (B, T, 8) too.

        With ``starts`` (B ints) and ``length`` L: the windows t = start .. start+L-1 of those
        sequences instead, (B, L, ...) (the trainer's ``window``)."""
        idx = torch.as_tensor(indices, dtype=torch.long).to(self.device)
        if starts is None:
            image, tactile, joints = self._image[idx], self._tactile[idx], self._joints[idx]
            target = self._joints_target[idx] if self.has_joints_target else None
        else:
            t = self.length
            starts = torch.as_tensor(starts, dtype=torch.long)
            if length is None or starts.shape != idx.shape:
                raise ValueError("batch: starts needs one start per index, and a length")
            if not (2 <= length <= t) or bool((starts < 0).any() | (starts + length > t).any()):
                raise ValueError(
                    f"batch: windows of length {length} at starts {starts.tolist()} do not fit "
                    f"in sequences of {t} ticks (expected 2 <= length and start + length <= {t})"
                )
            ticks = (starts[:, None] + torch.arange(length)).to(self.device)  # (B, L)
            rows = idx[:, None]
            image, tactile = self._image[rows, ticks], self._tactile[rows, ticks]
            joints = self._joints[rows, ticks]
            target = self._joints_target[rows, ticks] if self.has_joints_target else None
        image = image.permute(0, 1, 4, 2, 3).float().div_(255.0)
        out = {
            "image": image.contiguous(),
            "tactile": tactile.clamp(0, 1),
            "joints": joints.clamp(0, 1),
        }
        if target is not None:  # (B, T, 8): the labels, where they are not the next joints
            out["joints_target"] = target.clamp(0, 1)
        return out

    @property
    def length(self) -> int:
        """T, the ticks of every sequence."""
        return int(self._joints.shape[1])


def add_noise(batch: dict, image_std: float, joints_std: float, generator=None) -> dict:
    """Input noise for robustness (Gaussian, in [0, 1] units, clipped back to [0, 1]) on images and
    joints; tactility and the targets stay clean. Returns a new dict. The noise is drawn where
    the batch is, so ``generator`` must be on its device."""
    out = dict(batch)
    for k, std in (("image", image_std), ("joints", joints_std)):
        if std > 0:
            x = batch[k]
            noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
            noise = noise * std
            out[k] = (x + noise).clamp_(0, 1)
    return out
