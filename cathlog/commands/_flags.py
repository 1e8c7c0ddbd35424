"""A verb's flags, declared once: from the fields of its config dataclass.

::

    FLAGS = ConfigFlags(RecordConfig)                      # every field is a flag
    FLAGS = ConfigFlags(TrainConfig, ["algo", "env.phantom", Flag("progress", "--quiet")])
    FLAGS.add_to(parser)                                  # argparse arguments
    config = FLAGS.build(args)                            # the typed config (validated)

A field ``episodes: int = 10  # how many episodes`` becomes ``--episodes N`` with
``type=int``, the help text ``how many episodes (default: 10)``. The help comes from
``field(metadata={"help": ...})``, else from the field's comment (the one on its line, or the
block of comment lines right above it); a :class:`Flag` of the verb may say it in other words.
``Literal[...]`` (or ``metadata={"choices": ...}``) gives the choices; ``X | None`` takes the
type of ``X``; ``tuple[T, ...]`` takes one or more values; a ``bool`` that defaults to False
is a switch ``--name``, one that defaults to True a switch ``--no-name``. A field of a nested
config is named by its path (``env.phantom``) and becomes ``--phantom``. A field without a
default is required (or positional when its :class:`Flag` names it without dashes).

A bad value (``--episodes x``, ``--frames gif``) is argparse's one line naming the flag and
exit status 2; the config's own ``__post_init__`` refuses the rest with a ``ConfigError``
naming the flag, which the ``cathlog`` command prints and exits 2 for.

So adding a flag to a verb is adding one field (with its comment) to the verb's config. This
module depends on nothing of cathlog (``cathlog --help`` imports it for no verb at all).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import io
import textwrap
import tokenize
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_MISSING = dataclasses.MISSING


@dataclass(frozen=True)
class Flag:
    """How one config field appears on the command line, where the default rules do not fit."""

    path: str  # the field: "episodes", or "env.phantom" for a nested config's field
    name: str = ""  # "" = --<field-name-with-dashes>; a name without dashes is positional
    help: str = ""  # "" = the field's metadata["help"] or its comment
    short: str = ""  # a one-letter alias, e.g. "-o"
    choices: tuple[Any, ...] = ()  # () = a Literal type's values, else any
    metavar: str | None = None
    nargs: str | None = None  # for a tuple field: "+" (default) or "*"
    convert: Callable[[str], Any] | None = None  # parses the text (default: the field's type)
    repeat: bool = False  # a tuple field given one value per flag: --set A=1 --set B=2
    required: bool | None = None  # None = required when the field has no default
    default_text: str | None = None  # what --help says the default is; "" = say nothing


@dataclass(frozen=True)
class _Arg:
    flag: Flag
    dest: str
    kind: type  # the field's (element) type
    default: Any
    is_tuple: bool
    choices: tuple[Any, ...]
    help: str


class ConfigFlags:
    """The flags of one config dataclass (see the module docstring).

    ``fields``: the field paths (or :class:`Flag` for those that need one) that are flags; None:
    every field of ``config`` that is not itself a config. ``unset``: every flag defaults to
    None and :meth:`values` returns only the flags given (for configs filled from a profile).
    """

    def __init__(
        self,
        config: type,
        fields: Sequence[str | Flag] | None = None,
        *,
        unset: bool = False,
    ):
        self.config = config
        self.unset = unset
        if fields is None:
            fields = [
                f.name
                for f in dataclasses.fields(config)
                if not dataclasses.is_dataclass(_hints(config)[f.name])
            ]
        self.args = [self._arg(f if isinstance(f, Flag) else Flag(f)) for f in fields]

    def _arg(self, flag: Flag) -> _Arg:
        owner, field = _field(self.config, flag.path)
        hint = _hints(owner)[field.name]
        kind, is_tuple, literal = _kind(hint)
        default = _default(field)
        choices = flag.choices or field.metadata.get("choices") or literal
        text = flag.help or field.metadata.get("help") or _comments(owner).get(field.name, "")
        return _Arg(
            flag=flag,
            dest=flag.path.replace(".", "__"),
            kind=kind,
            default=default,
            is_tuple=is_tuple,
            choices=tuple(choices),
            help=text,
        )

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        for arg in self.args:
            _add(parser, arg, self.unset)

    def values(self, args: argparse.Namespace) -> dict[str, Any]:
        """The flags' values by field path (with ``unset``: only the flags given)."""
        out = {}
        for arg in self.args:
            value = getattr(args, arg.dest)
            if self.unset and value is None:
                continue
            if arg.is_tuple and value is not None and not isinstance(value, tuple):
                value = tuple(value)
            out[arg.flag.path] = value
        return out

    def build(self, args: argparse.Namespace, **fixed: Any) -> Any:
        """The config from the parsed flags (``fixed``: fields set by the verb itself)."""
        return _build(self.config, {**self.values(args), **fixed})


def _add(parser: argparse.ArgumentParser, arg: _Arg, unset: bool) -> None:
    flag, default = arg.flag, arg.default
    positional = bool(flag.name) and not flag.name.startswith("-")
    required = flag.required if flag.required is not None else default is _MISSING
    kwargs: dict[str, Any] = {}
    if arg.kind is bool and not arg.is_tuple:
        # a switch: on when the default is off (--overwrite), off when it is on (--no-rrd)
        on = default is _MISSING or not default
        name = flag.name or ("--" if on else "--no-") + _dashed(flag.path)
        kwargs["action"] = "store_const"
        kwargs["const"] = on
        kwargs["default"] = None if unset else (not on)
        show = None
    else:
        name = flag.name or "--" + _dashed(flag.path)
        kwargs["type"] = flag.convert or arg.kind
        if arg.choices:
            kwargs["choices"] = arg.choices
        if flag.repeat:
            kwargs["action"] = "append"
        elif arg.is_tuple and flag.convert is None:
            kwargs["nargs"] = flag.nargs or "+"
        if flag.metavar is not None:
            kwargs["metavar"] = flag.metavar
        elif not positional and not arg.choices:
            kwargs["metavar"] = name.lstrip("-").upper().replace("-", "_")
        if unset:
            kwargs["default"] = None
        elif default is not _MISSING:
            listed = arg.is_tuple and (kwargs.get("nargs") or flag.repeat)
            kwargs["default"] = list(default) if listed else default
        elif not positional:
            kwargs["required"] = required
        show = None if (required or positional) else _shown(default)
    if flag.default_text is not None:
        show = flag.default_text or None
    text = arg.help.replace("%", "%%")
    if arg.kind is bool and not flag.name and not flag.help and name.startswith("--no-"):
        text = f"{text} (on by default; {name} turns it off)"
    if show is not None:
        text = f"{text} (default: {show})" if text else f"default: {show}"
    names = ([flag.short] if flag.short else []) + [name]
    if positional:
        parser.add_argument(name, help=text, **kwargs)
    else:
        parser.add_argument(*names, dest=arg.dest, help=text, **kwargs)


def _shown(default: Any) -> str:
    if default is None:
        return "none"
    if isinstance(default, str):
        return default if default else '""'
    if isinstance(default, tuple | list):
        return ",".join(str(v) for v in default) if default else "()"
    return str(default)


def _dashed(path: str) -> str:
    return path.rsplit(".", 1)[-1].replace("_", "-")


def _build(config: type, values: dict[str, Any]) -> Any:
    """``config(**values)``, the nested configs built from their ``a.b`` paths."""
    own = {k: v for k, v in values.items() if "." not in k}
    nested: dict[str, dict[str, Any]] = {}
    for path, value in values.items():
        if "." in path:
            head, rest = path.split(".", 1)
            nested.setdefault(head, {})[rest] = value
    for head, inner in nested.items():
        own[head] = _build(_hints(config)[head], inner)
    return config(**own)


def _field(config: type, path: str) -> tuple[type, dataclasses.Field]:
    owner = config
    *heads, leaf = path.split(".")
    for head in heads:
        owner = _hints(owner)[head]
    for f in dataclasses.fields(owner):
        if f.name == leaf:
            return owner, f
    raise AttributeError(f"{owner.__name__} has no field {leaf!r} (flag {path!r})")


def _default(field: dataclasses.Field) -> Any:
    if field.default is not _MISSING:
        return field.default
    if field.default_factory is not _MISSING:
        return field.default_factory()
    return _MISSING


def _kind(hint: Any) -> tuple[type, bool, tuple[Any, ...]]:
    """(element type, is a tuple, Literal choices) of a field's type."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return _kind(args[0])
    if origin is typing.Literal:
        values = typing.get_args(hint)
        return type(values[0]), False, values
    if origin is tuple:
        kind, _, choices = _kind(typing.get_args(hint)[0])
        return kind, True, choices
    if hint in (int, float, str, bool, Path):
        return hint, False, ()
    return str, False, ()


@functools.cache
def _hints(config: type) -> dict[str, Any]:
    return typing.get_type_hints(config)


@functools.cache
def _comments(config: type) -> dict[str, str]:
    """Each field's comment in the class source: on its line, else the comment lines above."""
    out: dict[str, str] = {}
    for klass in reversed(config.__mro__):
        if not dataclasses.is_dataclass(klass) or klass is object:
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        lines = source.splitlines()
        trailing = {}
        for tok in tokenize.generate_tokens(io.StringIO(source).readline):
            if tok.type == tokenize.COMMENT and lines[tok.start[0] - 1].strip() != tok.string:
                trailing[tok.start[0]] = tok.string.lstrip("#").strip()
        body = ast.parse(source).body[0]
        for node in getattr(body, "body", []):
            if not isinstance(node, ast.AnnAssign) or not isinstance(node.target, ast.Name):
                continue
            text = trailing.get(node.end_lineno) or trailing.get(node.lineno, "")
            if not text:
                above = []
                i = node.lineno - 2
                while i >= 0 and lines[i].strip().startswith("#"):
                    line = lines[i].strip().lstrip("#").strip()
                    if line.startswith("---"):  # a section header, not this field's comment
                        break
                    above.insert(0, line)
                    i -= 1
                text = " ".join(above)
            out[node.target.id] = text
    return out
