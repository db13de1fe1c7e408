"""Input checks shared by every block: a bad input raises a ValueError that names the argument,
what it got, and what was expected. Nothing fails silently.

Plumbing, not the paper's method.
"""

import torch


def check_tensor(name: str, x, ndim: int | None = None, shape=None, unit_range: bool = False):
    """Check that ``x`` is a finite floating-point tensor of the expected shape.

    ``shape`` is a tuple whose entries are ints (must match) or None (any size). ``unit_range``
    additionally requires every value to lie in [0, 1], the scaling of the paper's inputs.
    """
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if not x.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor (e.g. float32), got {x.dtype}")
    if ndim is not None and x.dim() != ndim:
        raise ValueError(
            f"{name}: expected {ndim} dimensions {_fmt(shape)}, got shape {tuple(x.shape)}"
        )
    if shape is not None:
        if x.dim() != len(shape) or any(
            s is not None and s != d for s, d in zip(shape, x.shape, strict=True)
        ):
            raise ValueError(f"{name}: expected shape {_fmt(shape)}, got {tuple(x.shape)}")
    if x.numel() == 0:
        return x
    lo, hi = torch.aminmax(x.detach())
    if not (torch.isfinite(lo) and torch.isfinite(hi)):
        raise ValueError(f"{name}: contains NaN or inf; expected finite values")
    if unit_range and (lo < 0 or hi > 1):
        raise ValueError(
            f"{name}: values must be scaled to [0, 1], got range [{lo.item():.4g}, {hi.item():.4g}]"
        )
    return x


def check_int(name: str, value, minimum: int = 1, none: bool = False, what: str = "") -> int:
    """Check that ``value`` is an int >= ``minimum`` (a bool is not an int here); None passes
    where ``none``. ``what`` names the quantity in the message ("ticks", "rollouts", ...)."""
    if none and value is None:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        expected = f"an integer >= {minimum}" + (f" {what}" if what else "")
        raise ValueError(f"{name}: expected {'None or ' if none else ''}{expected}, got {value!r}")
    return value


MAX_SEED = 2**63 - 1
"""The largest seed: numpy's int64, as a demo file stores its seed (a larger one would be refused
only when the demo is saved, after its episode)."""


def check_seed(name: str, seed, count: int = 1) -> int:
    """Check that ``seed`` is an int >= 0 whose ``count`` seeds (seed .. seed + count - 1, those
    a command may use) stay within ``MAX_SEED``."""
    check_int(name, seed, 0)
    if seed + count - 1 > MAX_SEED:
        raise ValueError(
            f"{name}: expected an integer from 0 to {MAX_SEED - count + 1} (the {count} seeds "
            f"from it must fit in an int64, as demo files store them), got {seed}"
        )
    return seed


def check_positive_int(name: str, value) -> int:
    """Check that ``value`` is an int >= 1 (bins, attention points, sizes)."""
    return check_int(name, value, 1)


def check_number(
    name: str, value, lo: float, hi: float | None = None, hi_open=True, lo_open=False, what=""
) -> float:
    """Check that ``value`` is a finite real number (not a bool) in the interval from ``lo`` to
    ``hi`` (None: no upper end), closed unless ``lo_open`` / ``hi_open``; returns it as a float.
    ``what`` says what the number is ("a std in rad", ...)."""
    import math

    if hi is None:
        expected = f"a number {'>' if lo_open else '>='} {lo}"
    else:
        expected = f"a number in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
    number = not isinstance(value, bool) and isinstance(value, int | float)
    if not (number and math.isfinite(value)) or not (
        (value > lo if lo_open else value >= lo)
        and (hi is None or (value < hi if hi_open else value <= hi))
    ):
        raise ValueError(f"{name}: expected {what + ', ' if what else ''}{expected}, got {value!r}")
    return float(value)


def check_positive_float(name: str, value) -> float:
    """Check that ``value`` is a finite number > 0 (sigma, temperature, widths)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number > 0, got {value!r}") from None
    if not (v > 0 and v < float("inf")):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return v


def _fmt(shape) -> str:
    if shape is None:
        return ""
    return "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
