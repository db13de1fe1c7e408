"""Shared fixtures of the simulator tests: one UnzipEnv per test module (compiling costs ~0.1 s, the
first renderer ~0.5 s)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402

from zipdpl.sim import UnzipEnv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = UnzipEnv()
    yield e
    e.close()
