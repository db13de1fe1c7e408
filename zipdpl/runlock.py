"""A run folder's lock: one training writes a run folder at a time. Plumbing, not the method.

    with run_lock("out/train/D"):
        train(...)

Two trainings into one folder would interleave their log rows and leave one run's checkpoint
under the other's log. The lock is an exclusive ``flock`` on the folder itself (Linux and macOS):
the operating system drops it when the process ends, however it ends, so a killed run never
leaves a stale lock. The same thread may take it again inside (``train`` takes it, and so does
the ``train`` command around its check of the folder); another thread of the process may not (a
widget's callback in Jupyter runs in one): ``flock`` knows processes, not threads, so the
process keeps its own record of which thread holds which folder.
"""

import fcntl
import os
import threading
from contextlib import contextmanager

from zipdpl.atomic import check_folder

_held: dict[str, list] = {}  # folder -> [fd, depth, thread]: the locks this process holds
_guard = threading.Lock()  # around ``_held``


class RunFolderBusy(ValueError):
    """Another process is training into the folder."""


@contextmanager
def run_lock(folder):
    """Hold the lock of run folder ``folder`` (made if missing) while the block runs, or raise
    ``RunFolderBusy`` at once if another process holds it. A folder that cannot be made or
    written in (a file, /proc, no permission) is refused first, as ``--out``."""
    folder = check_folder("--out", folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(folder)
    me = threading.get_ident()
    with _guard:
        held = _held.get(key)
        if held is not None and held[2] != me:
            raise RunFolderBusy(
                f"--out {folder}: another training of this process (in another thread) is "
                "writing this run folder now; wait for it to end, or choose another --out"
            )
        if held is None:
            fd = os.open(key, os.O_RDONLY)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunFolderBusy(
                    f"--out {folder}: another training is writing this run folder now; wait for "
                    "it to end, or choose another --out"
                ) from None
            held = _held[key] = [fd, 0, me]
        held[1] += 1
    try:
        yield
    finally:
        with _guard:
            held[1] -= 1
            if held[1] == 0:  # the outermost block of the thread that holds it
                del _held[key]
                fcntl.flock(held[0], fcntl.LOCK_UN)
                os.close(held[0])
