"""CPU speed settings for training. Plumbing, not the paper's method.

A training batch at the paper's sizes (18 sequences x 200 steps of 64x64 images) makes activations
of ~180 MB each. glibc's malloc hands allocations that large straight to the operating system
(mmap) and gives them back on free, so every forward and backward pass faults ~45,000 fresh pages
per tensor back in, and zeroes them. On this project's 2-core machine that doubled the epoch time.
``keep_freed_memory()`` tells malloc to serve every allocation from its heap and keep what is freed,
so the next batch reuses the same memory. It changes no result, only where memory comes from.

``flush_denormals()`` (second): as training goes on, more and more
intermediate values become *subnormal* floats (below 1.2e-38 in float32), e.g. the SMT's softmax
over 1000 bins, far from the joint's value, and their gradients. x86 CPUs compute with subnormals
many times slower than with normal floats, so the epochs grew from about 6 s to 11 s (model B, one
thread) over the first 20 epochs. Flushing them to zero (``torch.set_flush_denormal``) took a
forward and backward pass of model B at epoch 20 from 3.5-4.2 s to 2.2 s. It changes values only
below 1.2e-38, far under anything the losses can resolve; results stay deterministic.
"""

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1  # mallopt parameters from glibc's malloc.h
_M_MMAP_MAX = -4
_done = False


def keep_freed_memory() -> bool:
    """On Linux with glibc, keep freed memory for reuse (see the module docstring).

    Returns True if the setting took effect; elsewhere (macOS, Windows, musl) it does nothing.
    Idempotent and process-wide; the price is that the process keeps its peak memory.
    """
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    ok = mallopt(_M_MMAP_MAX, 0) == 1 and mallopt(_M_TRIM_THRESHOLD, 2**31 - 1) == 1
    _done = ok
    return ok


def flush_denormals() -> bool:
    """Treat subnormal floats as zero on this CPU (see the module docstring); process-wide.

    Returns True if the CPU supports it (x86 with SSE3), False otherwise (then nothing changes).
    """
    import torch

    return bool(torch.set_flush_denormal(True))
