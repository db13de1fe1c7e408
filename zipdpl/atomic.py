"""Atomic file writes: a file is written whole or not at all. Plumbing, not the paper's method.

    with atomic_path("out/run/checkpoint.pt") as tmp:
        torch.save(payload, tmp)

The data goes to a temporary file in the target's folder, which then replaces the target in one
``os.replace``. An interrupted run leaves the old file (or none), never a half-written one, and
no temporary file behind. Demos, checkpoints, logs, evaluation results and the demo's outputs are
all written this way.
"""

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path, suffix: str = ".tmp"):
    """Yield a temporary path beside ``path``; on leaving without error it becomes ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=suffix, dir=path.parent)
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


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)
