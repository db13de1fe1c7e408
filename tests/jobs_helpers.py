"""Jobs for the back ends' tests (tests/test_jobs.py, tests/test_ray.py), importable by name in
spawned and Ray workers (tests/ is on their path): jobs that fail, die or dawdle on purpose."""

import os
import signal
import time
from pathlib import Path


def square(x):
    return x * x


def refuse(job):
    """(value, bad): the job whose value is ``bad`` raises."""
    value, bad = job
    if value == bad:
        raise ValueError(f"job {value} refuses on purpose")
    return value


def die_once(job):
    """(value, marks folder): the first attempt at value 1 kills its own process (kill -9); each
    attempt leaves a mark ``ran_<value>_<pid>``."""
    value, marks = job
    (Path(marks) / f"ran_{value}_{os.getpid()}").touch()
    if value == 1 and not (Path(marks) / "killed").exists():
        (Path(marks) / "killed").touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return value


def die_always(job):
    """Every attempt kills its own process (kill -9)."""
    os.kill(os.getpid(), signal.SIGKILL)


def _model_and_seed(job):
    from zipdpl.model import model_name

    return model_name(job.cfg)[0], job.seed


def kill_once(job, victim, marks):
    """A reproduction's run (``zipdpl.reproduce.run_one``), except that the first attempt at
    ``victim`` (model letter, training seed) kills its own worker (kill -9) after its training
    and before its evaluation, leaving the mark ``killed``."""
    import zipdpl.evaluate
    from zipdpl.reproduce import run_one

    if _model_and_seed(job) == tuple(victim) and not (Path(marks) / "killed").exists():

        def die(*args, **kw):
            (Path(marks) / "killed").touch()
            os.kill(os.getpid(), signal.SIGKILL)

        zipdpl.evaluate.evaluate = die  # train_and_evaluate looks it up at its call
    return run_one(job)


def fail_for(job, victim):
    """A reproduction's run that raises for ``victim`` (model letter, training seed)."""
    from zipdpl.reproduce import run_one

    if _model_and_seed(job) == tuple(victim):
        raise RuntimeError(f"run {victim[0]} seed {victim[1]} fails on purpose")
    return run_one(job)


def slow(job, seconds):
    """A reproduction's run, ``seconds`` late (so that a driver can be killed in the middle)."""
    from zipdpl.reproduce import run_one

    time.sleep(seconds)
    return run_one(job)
