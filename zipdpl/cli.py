"""Command-line flags made from a config dataclass: one default and one help text per setting.

In the manner of CleanRL, a command's settings are the fields of a dataclass (``TrainConfig``), each
with a one-line docstring under it; this module turns every field into a flag whose help is that
docstring and whose default is the field's, so that the two can never disagree:

    p = argparse.ArgumentParser()
    add_config_flags(p, TrainConfig, skip={"overrides"}, aliases={"val_demos": ["--val"]})
    given = config_flags_given(p.parse_args(), TrainConfig)   # only the flags typed
    tc = TrainConfig(**given)

A field ``batch_size`` becomes ``--batch-size``; ``int | None`` fields also take ``none``; tuples
take comma-separated values (``--betas 0.9,0.99``); booleans take ``--name`` / ``--no-name``.
Flags that are not typed are left out of ``config_flags_given``, so a caller can tell a value the
user asked for from a default.

Plumbing, not the paper's method.
"""

import argparse
import ast
import dataclasses
import inspect
import textwrap
import types
import typing


def field_docs(cls) -> dict[str, str]:
    """{field: its docstring}: the string literal written under each field of dataclass ``cls``."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def as_flag(message: str, flags: dict[str, str]) -> str:
    """A function's refusal as the flag the user typed: with ``flags`` {"warmup_ticks":
    "--warmup"}, "warmup_ticks: expected ..." becomes "--warmup: expected ...". A message that
    names no parameter of ``flags`` is returned as it is."""
    name, sep, rest = message.partition(":")
    if sep and name in flags:
        return f"{flags[name]}:{rest}"
    return message


def parser_flags(parser, **more) -> dict[str, str]:
    """{dest: its flag} for the optional arguments of an argparse ``parser`` (its longest name),
    and ``more`` ({parameter: flag} where a function's parameter is not the flag's dest): what
    ``as_flag`` needs to name the flag of a command's refusal."""
    flags = {a.dest: max(a.option_strings, key=len) for a in parser._actions if a.option_strings}
    return {**flags, **more}


def _converter(tp, default):
    """A function str -> value for a field annotated ``tp`` (None where the type is unknown)."""
    optional = False
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        optional = len(args) < len(typing.get_args(tp))
        tp = args[0] if len(args) == 1 else str
    if tp is tuple or typing.get_origin(tp) is tuple:
        kind = type(default[0]) if default else float

        def conv(s):
            return tuple(kind(x) for x in s.split(","))

        conv.__name__ = f"comma-separated {kind.__name__}"  # argparse's "invalid ... value"
    elif tp in (int, float, str):
        conv = tp
    else:
        return None
    if not optional:
        return conv

    def conv_optional(s):
        return None if s.lower() == "none" else conv(s)

    return conv_optional


def _metavar(tp) -> str | None:
    text = str(tp).replace("<class '", "").replace("'>", "")
    return text.upper().replace(" ", "")


def add_config_flags(parser, cls, skip=(), aliases=None, shown=None):
    """Add one flag per field of dataclass ``cls`` (except ``skip``) to ``parser``. ``aliases``:
    {field: [other flag names]}; ``shown``: {field: the default as the help shows it, where the
    command fills it in itself}."""
    aliases = aliases or {}
    shown = shown or {}
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        doc = docs.get(f.name, "")
        value = ",".join(map(str, default)) if isinstance(default, tuple) else default
        text = f"{doc} (default: {shown.get(f.name, value)})".replace("%", "%%")
        names = [flag, *aliases.get(f.name, [])]
        if hints[f.name] is bool:
            parser.add_argument(
                *names,
                dest=f.name,
                action=argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,
                help=text,
            )
            continue
        conv = _converter(hints[f.name], default)
        if conv is None:
            raise TypeError(f"{cls.__name__}.{f.name}: no command-line form for {hints[f.name]}")
        parser.add_argument(
            *names,
            dest=f.name,
            type=conv,
            default=argparse.SUPPRESS,
            metavar=_metavar(hints[f.name]),
            help=text,
        )


def config_flags_given(namespace, cls) -> dict:
    """The fields of ``cls`` whose flags were typed, with their values."""
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in vars(namespace).items() if k in names}
