"""The simulator tests run MuJoCo single-threaded, as the benchmark does (the ``env`` fixture is in
tests/conftest.py)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
