"""Helper processes that end with their parent. Plumbing, not the paper's method.

    from zipdpl.lifeline import end_with_parent
    end_with_parent(parent_pid)   # in the helper: it exits once that process is gone

A process started by another (an evaluation's worker, the meshcat server) outlives it when the
parent is killed (``kill -9``, a notebook kernel restarted, a terminal closed): nothing tells it,
and it goes on running trials nobody will read, or listening on a port. ``end_with_parent``
starts a daemon thread that watches ``os.getppid()``: when the parent is gone the process is
adopted by another (PID 1, or a subreaper) and its parent id changes, and the helper exits within
``poll_s``. Polling, not Linux's ``prctl(PR_SET_PDEATHSIG)``: that fires when the parent *thread*
that started the helper ends, which is not the parent's end, and only on Linux.
"""

import os
import threading
import time

POLL_S = 0.5  # seconds between two looks at the parent


def end_with_parent(parent_pid: int | None = None, poll_s: float = POLL_S) -> threading.Thread:
    """Exit this process (``os._exit``, status 1: no clean-up runs, there is nobody to report
    to) once process ``parent_pid`` (default: the present parent) is no longer its parent.
    Returns the watching thread (a daemon: it does not keep the process alive)."""
    parent = os.getppid() if parent_pid is None else int(parent_pid)

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    thread = threading.Thread(target=watch, name="end-with-parent", daemon=True)
    thread.start()
    return thread
