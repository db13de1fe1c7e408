"""Fixtures shared by the test suite."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Six sample demos cut to 20 ticks (tests/tiny.py), for the training and data tests."""
    from tiny import make_tiny_demos

    return make_tiny_demos(tmp_path_factory.mktemp("demos"))


@pytest.fixture(scope="module")
def env():
    """One UnzipEnv per test module (compiling costs ~0.1 s, the first renderer ~0.5 s)."""
    from zipdpl.sim import UnzipEnv

    e = UnzipEnv()
    yield e
    e.close()
