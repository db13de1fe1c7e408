"""Fixtures shared by the test suite."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco


@pytest.fixture(scope="module")
def env():
    """One UnzipEnv per test module (compiling costs ~0.1 s, the first renderer ~0.5 s)."""
    from zipdpl.sim import UnzipEnv

    e = UnzipEnv()
    yield e
    e.close()
