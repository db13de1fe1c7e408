"""Check for notebook 03's exercise: the sensor layout (2, 4, 4, 3) -> 6 channels of 4 x 4.

``check_to_channels(my_to_channels)`` runs the learner's function on labelled readings (each value
says which finger, row, column and axis it came from) and on random batches with one, two and no
leading axes, and compares with ``zipdpl.tactile.to_channels`` (channel = finger * 3 + axis).
"""

import torch

from zipdpl.exercises import CheckFailed, expect_close, run_check
from zipdpl.tactile import AXES, CHANNELS, COLS, FINGERS, ROWS, to_channels

AXIS_NAMES = ("normal", "shear_1", "shear_2")


def _labelled() -> torch.Tensor:
    """(2, 4, 4, 3) readings whose value encodes its place: 1000 f + 100 r + 10 c + a + 1."""
    f = torch.arange(FINGERS).view(-1, 1, 1, 1)
    r = torch.arange(ROWS).view(1, -1, 1, 1)
    c = torch.arange(COLS).view(1, 1, -1, 1)
    a = torch.arange(AXES).view(1, 1, 1, -1)
    return (1000 * f + 100 * r + 10 * c + a + 1).double()


def _describe(value: float) -> str:
    v = int(round(value)) - 1
    f, r, c, a = v // 1000, (v // 100) % 10, (v // 10) % 10, v % 10
    if not (0 <= f < FINGERS and 0 <= r < ROWS and 0 <= c < COLS and 0 <= a < AXES):
        return f"the value {value:g}, which is no reading of the input"
    return f"finger {f}'s {AXIS_NAMES[a]} at row {r}, column {c}"


def _check_to_channels(fn):
    # 1. One reading, labelled: say exactly which taxel landed where.
    x = _labelled()
    got = torch.as_tensor(fn(x.clone()))
    if tuple(got.shape) != (CHANNELS, ROWS, COLS):
        raise CheckFailed(
            f"for input shape (2, 4, 4, 3) expected output shape (6, 4, 4), got {tuple(got.shape)}"
        )
    want = to_channels(x)
    for ch in range(CHANNELS):
        for r in range(ROWS):
            for c in range(COLS):
                if got[ch, r, c].item() != want[ch, r, c].item():
                    raise CheckFailed(
                        f"channel {ch}, row {r}, column {c} should hold "
                        f"{_describe(want[ch, r, c].item())} (channel = finger * 3 + axis), "
                        f"but holds {_describe(got[ch, r, c].item())}"
                    )
    # 2. Leading axes (a batch, a batch of sequences) are kept as they are.
    g = torch.Generator().manual_seed(3)
    for lead in ((5,), (2, 7)):
        x = torch.rand(*lead, FINGERS, ROWS, COLS, AXES, generator=g)
        expect_close(f"input shape {tuple(x.shape)}", fn(x.clone()), to_channels(x), atol=0)


def check_to_channels(fn) -> bool:
    """``fn(readings)``: (..., 2, 4, 4, 3) (finger, row, col, axis) -> (..., 6, 4, 4)."""
    return run_check("to_channels: (..., 2, 4, 4, 3) -> (..., 6, 4, 4)", fn, _check_to_channels)
