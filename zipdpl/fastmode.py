"""The fast mode: one flag that shrinks sizes so that notebooks and commands run quickly under test.

Set the environment variable ``ZIPDPL_FAST=1`` (``make test`` does) and every notebook and command
that picks its sizes with :func:`pick` takes the small value; a learner, who has no such variable,
gets the full sizes::

    epochs = pick(full=300, fast=3)

A command never shrinks a value the user typed: a flag wins over the fast mode, and what the fast
mode did shrink is said in one line (``say``), e.g. ``fast mode (ZIPDPL_FAST): 2 trials per bag
state (--trials wins)``.
"""

import os

ENV_VAR = "ZIPDPL_FAST"


def fast_mode() -> bool:
    """True when ``ZIPDPL_FAST`` is set to anything but "", "0", "false" or "no"."""
    return os.environ.get(ENV_VAR, "").strip().lower() not in ("", "0", "false", "no")


def pick(full, fast):
    """Return ``fast`` in the fast mode (under test), ``full`` otherwise (a learner's run)."""
    return fast if fast_mode() else full


def say(shrunk: str, flag: str) -> None:
    """Print that the fast mode set ``shrunk`` ("2 epochs") and which ``flag`` would win over it."""
    print(f"fast mode ({ENV_VAR}): {shrunk} ({flag} wins)", flush=True)


def flag_or_pick(typed, full, fast, flag: str, shrunk: str):
    """A command-line value: ``typed`` where the user typed it (not None), else ``pick(full,
    fast)``; in the fast mode that says what it set: ``shrunk`` with ``{}`` for the value
    ("{} trials per bag state") and the ``flag`` that would win."""
    if typed is not None:
        return typed
    if not fast_mode():
        return full
    say(shrunk.format(fast), flag)
    return fast
