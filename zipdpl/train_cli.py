"""The ``train`` command: ``python -m zipdpl train`` and its flags, one per ``TrainConfig`` field.

    python -m zipdpl train --variant D --data data/demos --seed 0 --out out/train/D   # the recipe
    python -m zipdpl train ... --resume              # continue an interrupted run exactly
    python -m zipdpl train ... --overwrite           # replace the run in --out
    python -m zipdpl train ... --full                # the paper's setting (10,000 epochs; a GPU)
    python -m zipdpl train ... --set num_points=4    # any ModelConfig field
    python -m zipdpl train ... --release D.pt        # also write the checkpoint for committing
    python -m zipdpl train ... --resume --release last.pt --release-weights last
                                                     # a finished averaging run's last weights

The command refuses to start a fresh run in a folder that holds a checkpoint or a log (``--resume``
continues it, ``--overwrite`` replaces it), and a run folder that another training is writing
(zipdpl/runlock.py). A resumed run whose checkpoint has reached ``--epochs`` says so and trains
nothing. Ctrl-C stops a run at once and prints how to resume it (the last checkpoint is kept).
The loop itself is zipdpl/train.py; studies that change it (zipdpl/research/) call ``main`` with
their ``Hooks``.

Plumbing, not the paper's method.
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import zipdpl
from zipdpl.atomic import check_writable
from zipdpl.checkpoint import RELEASE_WEIGHTS, RUN_CHECKPOINT, load_checkpoint, release_checkpoint
from zipdpl.cli import as_flag, parser_flags
from zipdpl.fastmode import say
from zipdpl.model import PAPER_FORM, ModelConfig
from zipdpl.runlock import run_lock
from zipdpl.train import (
    DEFAULT_EPOCHS,
    LOG,
    PAPER_EPOCHS,
    TERM_SYMBOLS,
    Hooks,
    TrainConfig,
    TrainingDiverged,
    check_config,
    fall_over_last,
    read_log,
    train,
)


def _parse_value(s: str):
    for conv in (int, float):
        try:
            return conv(s)
        except ValueError:
            pass
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    if "," in s:
        return tuple(_parse_value(x) for x in s.split(","))
    return s


def parse_settings(items) -> dict:
    """``--set FIELD=VALUE`` items -> {field: value}, each value an int, a float, a boolean, a
    tuple ("16,32") or else the string. ``train`` and ``bench train`` read their ``--set`` so.
    A FIELD that is not one of ``ModelConfig``'s is refused, naming its fields."""
    fields = [f.name for f in dataclasses.fields(ModelConfig)]
    settings = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        if k not in fields:
            raise ValueError(
                f"--set {item}: {k!r} is not a setting of the model; expected one of "
                f"ModelConfig's fields: {', '.join(fields)}"
            )
        settings[k] = _parse_value(v)
    return settings


FULL = {
    "epochs": PAPER_EPOCHS,
    "alpha_end_epoch": 1000,
    "joint_loss": "paper",
    "lr": 1e-3,
    "window": None,
    "window_to_end": False,
    "labels": "next_joints",
    "average_epochs": 0,
}
"""What ``--full`` sets of ``TrainConfig``: the paper's setting. 10,000 epochs of whole sequences at
Adam's lr 1e-3, alpha's ramp over the first 1,000, g_a as printed, the next joints as labels, the
last epoch's weights kept (no average); and of the model, ``FULL_MODEL``. A flag typed beside it
wins."""
FULL_MODEL = dict(PAPER_FORM)
"""What ``--full`` sets of the model: the paper's form (``zipdpl.model.PAPER_FORM``: the joints at
t+1 as its output, four attention points, no grid of the maps, the reading as the tactile
decoder's output)."""
FAST_EPOCHS = 2  # epochs in the fast mode (ZIPDPL_FAST=1) unless --epochs is typed


def parser(prog: str = "python -m zipdpl train", description: str | None = None):
    """The ``train`` command's flags: one per ``TrainConfig`` field (zipdpl/cli.py), plus --full,
    --set, --resume, --overwrite and --release. A study's command (zipdpl/research/) names itself
    with ``prog`` and ``description`` and adds its own flags."""
    from zipdpl.cli import add_config_flags

    p = argparse.ArgumentParser(prog=prog, description=description or __doc__.split("\n")[0])
    add_config_flags(
        p,
        TrainConfig,
        skip={"overrides"},
        aliases={"val_demos": ["--val"]},
        shown={"out": "out/train/VARIANT"},
    )
    p.add_argument(
        "--full",
        action="store_true",
        help=f"the paper's setting: {PAPER_EPOCHS} epochs of whole sequences at lr 1e-3, alpha's "
        "ramp over the first 1000, --joint-loss paper, --labels next_joints, no weight average, "
        "and the paper's model (the angle as the joint output, four points, no grid, the reading "
        "as the tactile output, no second heads); for a GPU; flags typed beside it win",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a ModelConfig field, e.g. --set num_points=4 (repeatable)",
    )
    run = p.add_mutually_exclusive_group()
    run.add_argument("--resume", action="store_true", help="continue the run in --out")
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="delete the run in --out (checkpoint, log, plot) and start afresh; without it, a "
        "fresh run into a folder that holds one is refused",
    )
    p.add_argument(
        "--release",
        default=None,
        metavar="PATH",
        help="also write the final checkpoint without optimizer state to PATH (for committing)",
    )
    p.add_argument(
        "--release-weights",
        choices=RELEASE_WEIGHTS,
        default="kept",
        help="the weights --release writes: kept (the checkpoint's model: the average with "
        "--average-epochs) or last (the last epoch's; an averaging run's other arm)",
    )
    return p


def config_from_args(argv, p: argparse.ArgumentParser | None = None):
    """The ``TrainConfig`` that ``python -m zipdpl train ARGV`` runs, and the other flags."""
    from zipdpl.cli import config_flags_given

    p = parser() if p is None else p
    a = p.parse_args(argv)
    given = config_flags_given(a, TrainConfig)
    fields = {**(FULL if a.full else {}), **given}
    if "epochs" not in given and zipdpl.fast_mode():
        fields["epochs"] = min(fields.get("epochs", DEFAULT_EPOCHS), FAST_EPOCHS)
        say(f"{fields['epochs']} epochs", "--epochs")
    overrides = dict(FULL_MODEL) if a.full else {}
    try:
        overrides.update(parse_settings(a.set))
    except ValueError as e:
        p.error(str(e))
    fields.setdefault("out", f"out/train/{fields.get('variant', TrainConfig.variant)}")
    try:
        tc = TrainConfig(overrides=overrides, **fields)
        check_config(tc)
    except (TypeError, ValueError) as e:
        p.error(_as_flag(str(e), overrides, p))
    return tc, a


def _as_flag(message: str, overrides: dict, p=None) -> str:
    """A refusal as the flag the user typed: "seed: ..." -> "--seed: ..." (the flags of ``p``,
    ``parser()`` or a study's); a ModelConfig field as "--set FIELD=...: ..."; the demos' split
    ("val: ...") as --val."""
    flags = parser_flags(p if p is not None else parser(), val="--val")
    return as_flag(message, {**flags, **{k: f"--set {k}={v}" for k, v in overrides.items()}})


RUN_FILES = (RUN_CHECKPOINT, LOG, "loss.png")  # what a run leaves in its folder


def check_fresh_run(out, overwrite: bool = False):
    """Refuse a fresh run into ``out`` where a run has left its checkpoint or log, unless
    ``overwrite``: then delete that run's files. (``python -m zipdpl train`` without --resume.)"""
    out = Path(out)
    found = [out / name for name in (RUN_CHECKPOINT, LOG) if (out / name).exists()]
    if not found:
        return
    if overwrite:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        print(f"--overwrite: deleted the run in {out}")
        return
    names = [f.name for f in found]
    if names[0] == RUN_CHECKPOINT:
        try:
            names[0] += f" of epoch {load_checkpoint(out / RUN_CHECKPOINT)['epoch']}"
        except ValueError:  # unreadable: named without its epoch
            pass
    what = ", ".join(names)
    raise ValueError(
        f"--out {out} holds a run ({what}): continue it with --resume, replace it with "
        "--overwrite, or choose another --out"
    )


def main(argv: list[str] | None = None, hooks: Hooks | None = None, p=None, make_hooks=None):
    """``python -m zipdpl train ARGV``; returns the exit code. A study's command passes its
    ``hooks``, or ``make_hooks(tc, args)`` that builds them from the parsed flags, and its own
    parser ``p`` (``parser(prog=...)`` with its flags added)."""
    tc, a = config_from_args(argv, p)
    command = (p.prog if p is not None else "python -m zipdpl train").replace("python -m ", "")
    out, t = Path(tc.out), time.time()
    ckpt_path = out / RUN_CHECKPOINT
    try:
        if make_hooks is not None:
            hooks = make_hooks(tc, a)
        if a.release:
            check_release(a.release, ckpt_path)
        elif a.release_weights != "kept":
            raise ValueError(
                f"--release-weights {a.release_weights}: says which weights --release writes; "
                "expected --release PATH beside it"
            )
        with run_lock(out):  # held from the folder's check to the run's end (zipdpl/runlock.py)
            if not a.resume:
                check_fresh_run(out, a.overwrite)
            elif ckpt_path.exists():
                done = load_checkpoint(ckpt_path)["epoch"]
                if done > tc.epochs:
                    raise ValueError(
                        f"--resume --epochs {tc.epochs}: the run in {out} has trained {done} "
                        f"epochs already, more than asked; its checkpoint stays at epoch {done} "
                        f"(a shorter run: another --out)"
                    )
                if done == tc.epochs:
                    print(f"the run in {out} has trained its {done} epochs already: nothing to do")
                    return _release(a, ckpt_path)
            _, path = train(tc, resume=a.resume, hooks=hooks)
    except TrainingDiverged as e:
        print(f"training stopped: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\ninterrupted: {_kept(ckpt_path)}; continue it with the same command and --resume",
              file=sys.stderr)  # fmt: skip
        return 130
    except OSError as e:  # a full disk, a folder that went away: the last checkpoint is kept
        print(f"{command}: {e}; {_kept(ckpt_path)}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"{command}: {_as_flag(str(e), tc.overrides, p)}", file=sys.stderr)
        return 2
    print(f"trained {tc.name()} for {tc.epochs} epochs in {time.time() - t:.0f} s; wrote {path}")
    rows = read_log(Path(path).parent / LOG)
    if len(rows) >= 2:  # issue 26's measure: have the predictive terms flattened?
        falls = ", ".join(
            f"{TERM_SYMBOLS[k]} {100 * v:.1f} %" for k, v in fall_over_last(rows).items()
        )
        print(f"the predictive terms' fall over the last fifth (a least-squares line): {falls}")
    return _release(a, path)


def check_release(release, ckpt_path: Path):
    """Refuse a ``--release`` path that cannot be written, or that is the run's own checkpoint,
    before the training starts."""
    check_writable("--release", release)
    if Path(release).resolve() == ckpt_path.resolve():
        raise ValueError(
            f"--release {release}: that is the run's own checkpoint; expected another file"
        )


def _release(a, path) -> int:
    if a.release:
        print(f"released {release_checkpoint(path, a.release, a.release_weights)}")
    return 0


def _kept(ckpt_path: Path) -> str:
    """What an interrupted run leaves: its last checkpoint, and at which epoch."""
    try:
        return (
            f"the last checkpoint {ckpt_path} (epoch {load_checkpoint(ckpt_path)['epoch']}) is kept"
        )
    except ValueError:
        return f"no checkpoint was written in {ckpt_path.parent} yet"


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
