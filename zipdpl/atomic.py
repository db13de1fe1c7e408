"""Atomic file writes: a file is written whole or not at all. Plumbing, not the paper's method.

    with atomic_path("out/run/checkpoint.pt") as tmp:
        torch.save(payload, tmp)

The data goes to a temporary file in the target's folder, which then replaces the target in one
``os.replace``. An interrupted run leaves the old file (or none), never a half-written one.
Demos, checkpoints, logs, evaluation results and the demo's outputs are all written this way.

The temporary file is hidden and named so that no pattern for the finished files matches it:
``.demo_000_i_seed0.npz.k2j4h1x9.tmp`` for ``demo_000_i_seed0.npz``, not ``*.npz``. A run killed
between the write and the rename (``kill -9``, a power cut) can still leave one behind;
``is_temporary`` recognises it, and ``zipdpl.data.find_demos`` skips and reports it.

``check_writable`` refuses an output path that cannot be written (a folder, a path under a
file, a folder without write permission), ``check_folder`` an output folder that cannot be made
or written, and ``check_distinct`` an output that is one of the inputs or another output (it
would replace it), for commands to call before the long work.
"""

import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path

TEMP_MARK = ".tmp"
# ``.NAME.XXXXXXXX.tmp`` (8 random characters from tempfile), with an optional extension after it
# (``.tmp.png``). Leftovers of older versions were not hidden and ended in ``.tmp.npz``.
_TEMP_NAME = re.compile(r"^.+\.[a-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?$")


@contextmanager
def atomic_path(path, suffix: str = ""):
    """Yield a temporary path beside ``path``; on leaving without error it becomes ``path``.
    ``suffix`` is added after ``.tmp`` for writers that need an extension (``.png``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_MARK + suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def is_temporary(path) -> bool:
    """True for a temporary file of ``atomic_path`` (this version's or an older one's) that an
    interrupted write left behind."""
    return bool(_TEMP_NAME.match(Path(path).name))


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)


def check_writable(name: str, path) -> Path:
    """Refuse an output ``path`` that cannot be written, naming the argument ``name``: a folder,
    a path below a file, or a folder without write permission. Call it before the work whose
    results go there; nothing is created."""
    path = Path(path)
    if path.is_dir():
        example = {"--csv": "out.csv", "--release": "model.pt", "--table": "table.md"}
        raise ValueError(
            f"{name}: {path} is a folder; expected a file name, e.g. "
            f"{path}/{example.get(name, 'out.json')}"
        )
    folder = _nearest_existing(path.parent)
    if not folder.is_dir():
        raise ValueError(f"{name}: cannot write {path}: {folder} is a file, not a folder")
    why = cannot_write_in(folder)
    if why:
        raise ValueError(f"{name}: cannot write {path}: {why}")
    return path


def cannot_write_in(folder: Path) -> str | None:
    """Why no new file can be made in the existing ``folder``, or None where one can. A file is
    made and deleted there: permission bits alone pass a root user, a read-only mount or /proc."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".zipdpl-probe-")
    except OSError as e:
        return f"cannot make a file in {folder} ({e.strerror})"
    os.close(fd)
    os.unlink(probe)
    return None


def _nearest_existing(path: Path) -> Path:
    """``path`` or the nearest of its parents that exists ("/" always does)."""
    while not path.exists():
        path = path.parent
    return path


def check_folder(name: str, path) -> Path:
    """Refuse an output folder ``path`` that cannot hold new files, naming the argument ``name``:
    an existing file, a path below a file, or a folder without write permission (its own, or the
    nearest existing folder's above it). Nothing is created."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{name}: {path} is a file; expected a folder (or a new folder's name)")
    folder = _nearest_existing(path)
    if not folder.is_dir():
        raise ValueError(f"{name}: cannot make the folder {path}: {folder} is a file")
    why = cannot_write_in(folder)
    if why:
        raise ValueError(
            f"{name}: {why}" if folder == path else f"{name}: cannot make {path}: {why}"
        )
    return path


def _same_file(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():  # ./m.pt and m.pt, a symbolic link and its target
        return True
    try:
        return os.path.samefile(a, b)  # hard links
    except OSError:  # one does not exist (yet)
        return False


def check_distinct(outputs: dict, inputs: dict | None = None):
    """Refuse an output that is one of the ``inputs`` (writing it would replace that input) or
    the same file as another output (the second would replace the first). ``outputs``,
    ``inputs``: {argument name: path}, e.g. {"--json": "m.pt"}, {"--checkpoint": "m.pt"}."""
    seen = [(name, Path(p), "input") for name, p in (inputs or {}).items() if p is not None]
    for name, p in outputs.items():
        if p is None:
            continue
        for other, q, kind in seen:
            if _same_file(Path(p), q):
                raise ValueError(
                    f"{name}: {p} is the {kind} of {other} ({q}); writing it would replace "
                    f"{'that input' if kind == 'input' else 'the first'}: expected another file"
                )
        seen.append((name, Path(p), "output"))
