"""One schema mechanism for every YAML file ct-pin reads: scenarios, sweeps, shapes, rule bases.

A file format is a frozen dataclass; its fields and type hints are the schema. :func:`build`
turns plain data (parsed YAML) into an instance, and every error it raises is a
:class:`~ct_pin.errors.ConfigError` naming the file, the dotted field path
(``controller.gains.kp[2]``, ``grid.noise``) and what would be valid.

Types understood (anything else is a programming error):

- ``float``: a finite number; YAML ints and strings that spell a number (``"1e3"``, which
  PyYAML reads as a string) are accepted, bools and NaN / inf are not.
- ``int``: an integer (also ``2.0`` and ``"1e3"``); never a bool.
- ``str``, ``bool``, ``Any``, ``None`` (in ``X | None``).
- ``Literal[...]``: one of the listed values (compared with their types: ``true`` is not 1).
- ``tuple[T, ...]`` (a list), ``tuple[A, B, C]`` (a list of exactly that many).
- ``dict[str, T]``: a mapping of any keys to ``T`` (errors name ``field.key``).
- a nested frozen dataclass: a mapping of its fields; unknown keys are errors listing the valid
  keys, fields without a default are required.
- unions ``A | B``: the alternative that takes the value's kind (mapping, list, number, ...).
- ``Annotated[T, Range(...) | Length(...) | Pattern(...)]``: bounds on the value;
  ``Annotated[T, Text("[low, high]")]`` says in words what it must be.

Rules that involve several fields stay in the dataclass's ``__post_init__``: it raises
:class:`InvalidError` (field relative to that dataclass) or a ConfigError without a path,
and :func:`build` turns it into a ConfigError with the file and the full dotted path.

Also here: :func:`merge` (deep merge, the one rule of ``base:`` files and ``--set``),
:func:`assign` (set a dotted field in plain data, the core of ``--set``), :func:`resolve_paths`
(relative path fields of a file made absolute), :func:`to_plain` and :func:`attribute_docs`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import inspect
import math
import numbers
import re
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn, get_args, get_origin, get_type_hints

from ct_pin.errors import ConfigError

__all__ = [
    "InvalidError",
    "Length",
    "Pattern",
    "Range",
    "Text",
    "assign",
    "attribute_docs",
    "build",
    "convert",
    "describe",
    "internal_field",
    "join",
    "keys",
    "located",
    "merge",
    "path_field",
    "path_special",
    "resolve_paths",
    "to_plain",
    "yaml_fields",
]

_INTERNAL = "ct_pin.schema.internal"
_PATH = "ct_pin.schema.path"
_NUMBER_RE = re.compile(r"[-+]?(?:\d[\d_]*\.?[\d_]*|\.\d[\d_]*)(?:[eE][-+]?\d+)?")
_INT_RE = re.compile(r"[-+]?\d[\d_]*")
_SEGMENT_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


class InvalidError(ValueError):
    """Raised by a format's ``__post_init__``: which field is wrong and what would be valid.

    Args:
        field: the field, relative to the dataclass that raises it (``thrust_max``,
            ``mounts[2]``), or None for the dataclass as a whole.
        message: what is wrong and what would be valid.
    """

    def __init__(self, field: str | None, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


# ---------------------------------------------------------------------------- constraints
def _g(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """Bounds on a number: ``Annotated[float, Range(gt=0)]``."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None

    def describe(self) -> str:
        """``> 0``, ``in [0, 1]``, ``in (0, 180]``."""
        lo = ("(", self.gt) if self.gt is not None else ("[", self.ge)
        hi = (")", self.lt) if self.lt is not None else ("]", self.le)
        if lo[1] is not None and hi[1] is not None:
            return f"in {lo[0]}{_g(lo[1])}, {_g(hi[1])}{hi[0]}"
        if lo[1] is not None:
            return f"{'>' if lo[0] == '(' else '>='} {_g(lo[1])}"
        if hi[1] is not None:
            return f"{'<' if hi[0] == ')' else '<='} {_g(hi[1])}"
        return ""

    def ok(self, x: Any) -> bool:
        """Whether ``x`` lies within the bounds."""
        return (
            (self.gt is None or x > self.gt)
            and (self.ge is None or x >= self.ge)
            and (self.lt is None or x < self.lt)
            and (self.le is None or x <= self.le)
        )


@dataclass(frozen=True)
class Length:
    """Bounds on the length of a list or string: ``Annotated[tuple[float, ...], Length(1, 2)]``."""

    min: int = 0
    max: int | None = None

    def describe(self) -> str:
        """``(non-empty)``, ``with 1 or 2 elements``, ``with at least 3 elements``."""
        if self.max is None:
            return "(non-empty)" if self.min == 1 else f"with at least {self.min} elements"
        if self.max == self.min:
            return f"with {self.min} elements"
        if self.max == self.min + 1:
            return f"with {self.min} or {self.max} elements"
        return f"with {self.min} to {self.max} elements"

    def ok(self, x: Any) -> bool:
        """Whether ``len(x)`` lies within the bounds."""
        return self.min <= len(x) and (self.max is None or len(x) <= self.max)


@dataclass(frozen=True)
class Pattern:
    """A regular expression a string must match in full, and how to say it."""

    regex: str
    text: str

    def describe(self) -> str:
        """The ``text`` given."""
        return self.text

    def ok(self, x: Any) -> bool:
        """Whether ``x`` matches the expression in full."""
        return re.fullmatch(self.regex, x) is not None


@dataclass(frozen=True)
class Text:
    """What a value must be, in words, instead of its type's description (``[low, high]``)."""

    text: str


_Constraint = Range | Length | Pattern


def path_field(default: str, *, special: tuple[str, ...] = ()) -> Any:
    """A string field holding a file path, relative to the file that writes it.

    Args:
        default: the default value.
        special: values that are names, not paths (``paper``).
    """
    return dataclasses.field(default=default, metadata={_PATH: special})


def path_special(f: dataclasses.Field[Any]) -> tuple[str, ...] | None:
    """The names a path field takes that are not paths, or None for a non-path field."""
    special = f.metadata.get(_PATH)
    return None if special is None else tuple(special)


def internal_field(default: Any) -> Any:
    """A dataclass field that is not a YAML key (``Scenario.source``)."""
    return dataclasses.field(default=default, compare=False, metadata={_INTERNAL: True})


# ---------------------------------------------------------------------------- introspection
@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls, include_extras=True)


@functools.cache
def yaml_fields(cls: type) -> dict[str, dataclasses.Field[Any]]:
    """The fields of a format dataclass that are YAML keys, in order."""
    return {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get(_INTERNAL)}


def keys(cls: type) -> tuple[str, ...]:
    """The YAML keys of a format dataclass, in order."""
    return tuple(yaml_fields(cls))


def _required(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _unwrap(tp: Any) -> tuple[Any, tuple[_Constraint, ...]]:
    if get_origin(tp) is Annotated:
        base, *extra = get_args(tp)
        return base, tuple(c for c in extra if isinstance(c, _Constraint))
    return tp, ()


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (typing.Union, types.UnionType)


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _dataclass_of(tp: Any) -> type | None:
    """The dataclass a field holds (``X`` of ``X``, ``X | None``), or None."""
    base, _ = _unwrap(tp)
    if _is_dataclass_type(base):
        return typing.cast(type, base)
    if _is_union(base):
        found = [d for a in get_args(base) if (d := _dataclass_of(a)) is not None]
        return found[0] if len(found) == 1 else None
    return None


def _item_type(tp: Any, index: int) -> Any:
    """The type of element ``index`` of a list field, or None when it is not a list."""
    base, _ = _unwrap(tp)
    if _is_union(base):
        found = [t for a in get_args(base) if (t := _item_type(a, index)) is not None]
        return found[0] if len(found) == 1 else None
    if get_origin(base) is not tuple:
        return None
    args = get_args(base)
    if len(args) == 2 and args[1] is Ellipsis:
        return args[0]
    return args[index] if index < len(args) else args[-1]


# ---------------------------------------------------------------------------- descriptions
def _join_or(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def describe(tp: Any, plural: bool = False) -> str:
    """What a value of type ``tp`` must be, in words: ``a list of 3 numbers > 0``."""
    if get_origin(tp) is Annotated:
        for marker in get_args(tp)[1:]:
            if isinstance(marker, Text):
                return marker.text
    base, constraints = _unwrap(tp)
    text = _describe_base(base, plural)
    extra = " ".join(c.describe() for c in constraints)
    return f"{text} {extra}" if extra else text


def _describe_base(tp: Any, plural: bool) -> str:
    def noun(one: str, many: str) -> str:
        return many if plural else one

    if tp is Any:
        return noun("any value", "values")
    if tp is type(None):
        return "null"
    if tp is bool:
        return noun("true or false", "booleans (true or false)")
    if tp is int:
        return noun("an integer", "integers")
    if tp is float:
        return noun("a number", "numbers")
    if tp is str:
        return noun("a string", "strings")
    if _is_dataclass_type(tp):
        return noun("a mapping with keys ", "mappings with keys ") + ", ".join(keys(tp))
    origin = get_origin(tp)
    if origin is Literal:
        choices = [repr(a) for a in get_args(tp)]
        return _join_or(choices) if len(choices) <= 2 else "one of " + ", ".join(choices)
    if _is_union(tp):
        alts = [a for a in get_args(tp) if a is not type(None)] or [type(None)]
        return " or ".join(describe(a, plural) for a in alts)
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return noun("a list of ", "lists of ") + describe(args[0], plural=True)
        if len(set(args)) == 1:
            return noun("a list of ", "lists of ") + f"{len(args)} {describe(args[0], True)}"
        return noun("a list ", "lists ") + "[" + ", ".join(describe(a) for a in args) + "]"
    if origin in (dict, Mapping):
        return noun("a mapping of ", "mappings of ") + describe(get_args(tp)[1], plural=True)
    raise TypeError(f"schema: unsupported type {tp!r}")  # pragma: no cover


def _show(value: Any) -> str:
    try:
        text = repr(value)
    except ValueError:  # an int of more than 4300 digits
        return "a very large integer"
    return text if len(text) <= 80 else text[:76] + " ..."


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, numbers.Real):
        return "number"
    if isinstance(value, str):
        return "str"
    if isinstance(value, Mapping):
        return "mapping"
    if isinstance(value, list | tuple):
        return "list"
    return "other"


_ALL_KINDS = frozenset({"null", "bool", "number", "str", "mapping", "list", "other"})


@functools.cache
def _kinds(tp: Any) -> frozenset[str]:
    """The kinds of value (:func:`_kind`) that a type may accept."""
    base, _ = _unwrap(tp)
    if base is Any:
        return _ALL_KINDS
    if base is type(None):
        return frozenset({"null"})
    if base is bool:
        return frozenset({"bool"})
    if base in (int, float):
        return frozenset({"number", "str"})
    if base is str:
        return frozenset({"str"})
    if _is_dataclass_type(base) or get_origin(base) in (dict, Mapping):
        return frozenset({"mapping"})
    if get_origin(base) is tuple:
        return frozenset({"list"})
    if get_origin(base) is Literal:
        return frozenset(_kind(a) for a in get_args(base))
    if _is_union(base):
        return frozenset().union(*(_kinds(a) for a in get_args(base)))
    return _ALL_KINDS  # pragma: no cover


# ---------------------------------------------------------------------------- errors
def join(where: str, field: str | None) -> str:
    """A dotted field path: ``join("controller", "gains")``, ``join("kp", "[2]")``."""
    if not field:
        return where
    if not where:
        return field
    return where + field if field.startswith("[") else f"{where}.{field}"


def _error(message: str, source: str | None, where: str) -> ConfigError:
    err = ConfigError(message, source, where or None)
    err.located = True  # type: ignore[attr-defined]
    return err


def _fail(message: str, source: str | None, where: str) -> NoReturn:
    raise _error(message, source, where)


def _mismatch(tp: Any, value: Any, source: str | None, where: str) -> NoReturn:
    """The value is not of the type at all (a union then names all its alternatives)."""
    err = _error(f"must be {describe(tp)}, got {_show(value)}", source, where)
    err.mismatch = True  # type: ignore[attr-defined]
    raise err


@contextlib.contextmanager
def located(source: str | None, where: str = "") -> Iterator[None]:
    """Turn :class:`InvalidError` (or a ConfigError without a file) raised inside into one.

    The field of the error raised inside is taken relative to ``where``; a ConfigError that
    already names a file, or that this module raised, passes unchanged.
    """
    try:
        yield
    except InvalidError as exc:
        raise _error(exc.message, source, join(where, exc.field)) from None
    except ConfigError as exc:
        if exc.path is not None or getattr(exc, "located", False):
            raise
        err = type(exc)(exc.detail, source, join(where, exc.field) or None)
        err.located = True  # type: ignore[attr-defined]
        raise err from None


# ---------------------------------------------------------------------------- conversion
def build(cls: type, data: Any, source: str | None, where: str = "") -> Any:
    """Validate plain data against a format dataclass and return the instance.

    Args:
        cls: the format (a frozen dataclass).
        data: the parsed YAML mapping.
        source: the file it came from, named in every error (``<dict>`` when none).
        where: dotted path of ``data`` within its file (``controller``), "" at the top level.

    Raises:
        ConfigError: naming ``source``, the field and what would be valid.
    """
    fields = yaml_fields(cls)
    if not isinstance(data, Mapping):
        what = "the top level must" if not where else "must"
        _fail(
            f"{what} be a mapping with keys {', '.join(fields)}, got {_show(data)}", source, where
        )
    for k in data:
        if not isinstance(k, str) or k not in fields:
            near = difflib.get_close_matches(str(k), list(fields), n=1)
            hint = f"did you mean {near[0]}? " if near else ""
            _fail(
                f"unknown key; {hint}valid keys here: {', '.join(fields)}",
                source,
                join(where, str(k)),
            )
    required = [n for n, f in fields.items() if _required(f)]
    for name in required:
        if name not in data:
            _fail(
                f"missing required key; required keys here: {', '.join(required)}",
                source,
                join(where, name),
            )
    hints = _hints(cls)
    kwargs = {k: convert(v, hints[k], source, join(where, k)) for k, v in data.items()}
    with located(source, where):
        return cls(**kwargs)


def convert(value: Any, tp: Any, source: str | None, where: str) -> Any:
    """Validate and convert one value against a type (see the module docstring).

    Raises:
        ConfigError: naming ``source``, ``where`` and what would be valid.
    """
    base, constraints = _unwrap(tp)
    out = _convert_base(value, base, source, where, tp)
    for c in constraints:
        if not c.ok(out):
            _mismatch(tp, value, source, where)
    return out


def _as_float(value: Any) -> float | None:
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return None
    if isinstance(value, numbers.Real):
        try:
            return float(value)
        except OverflowError:
            return math.inf
    if isinstance(value, str) and _NUMBER_RE.fullmatch(value.strip()):
        with contextlib.suppress(ValueError):  # misplaced underscores: 1__0, 1_
            return float(value.strip())
    return None


def _convert_base(value: Any, tp: Any, source: str | None, where: str, full: Any) -> Any:
    if tp is Any:
        return value
    if _is_dataclass_type(tp):
        return build(tp, value, source, where)
    origin = get_origin(tp)
    if origin is Literal:
        for choice in get_args(tp):
            if type(value) is type(choice) and value == choice:
                return choice
        _mismatch(full, value, source, where)
    if _is_union(tp):
        return _convert_union(value, tp, source, where)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            _mismatch(full, value, source, where)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(v, args[0], source, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            _mismatch(full, value, source, where)
        return tuple(
            convert(v, a, source, f"{where}[{i}]")
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin in (dict, Mapping):
        key_tp, value_tp = get_args(tp)
        if not isinstance(value, Mapping):
            _mismatch(full, value, source, where)
        return {
            convert(k, key_tp, source, join(where, str(k))): convert(
                v, value_tp, source, join(where, str(k))
            )
            for k, v in value.items()
        }
    if tp is type(None):
        if value is not None:
            _mismatch(full, value, source, where)
        return None
    if tp is bool:
        if not isinstance(value, bool):
            _mismatch(full, value, source, where)
        return value
    if tp is str:
        if not isinstance(value, str):
            _mismatch(full, value, source, where)
        return value
    if tp is float:
        x = _as_float(value)
        if x is None:
            _mismatch(full, value, source, where)
        if not math.isfinite(x):
            _fail(f"must be a finite number, got {_show(value)}", source, where)
        return x
    if tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        if isinstance(value, str) and _INT_RE.fullmatch(value.strip()):
            with contextlib.suppress(ValueError):  # more than 4300 digits
                return int(value.strip())
        x = _as_float(value)
        if x is None or not math.isfinite(x) or not x.is_integer():
            _mismatch(full, value, source, where)
        return int(x)
    raise TypeError(f"schema: unsupported type {tp!r} at {where}")  # pragma: no cover


def _convert_union(value: Any, tp: Any, source: str | None, where: str) -> Any:
    kind = _kind(value)
    candidates = [a for a in get_args(tp) if kind in _kinds(a)]
    for alt in candidates:
        try:
            return convert(value, alt, source, where)
        except ConfigError as exc:
            # the one alternative for this kind of value, failing inside: its error says most
            shallow = getattr(exc, "mismatch", False) and (exc.field or "") == where
            if len(candidates) == 1 and not shallow:
                raise
    _mismatch(tp, value, source, where)


# ---------------------------------------------------------------------------- plain data
def merge(base: Any, over: Any) -> Any:
    """Deep merge: a mapping merges into a mapping key by key; anything else replaces."""
    if not (isinstance(base, Mapping) and isinstance(over, Mapping)):
        return over
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if k in out else v
    return out


def _parse_path(dotted: Any) -> list[str | int] | None:
    if not isinstance(dotted, str):
        return None
    parts: list[str | int] = []
    for segment in dotted.split("."):
        m = _SEGMENT_RE.fullmatch(segment)
        if m is None:
            return None
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def assign(cls: type, data: Any, dotted: str, value: Any, source: str | None) -> Any:
    """A copy of plain ``data`` (of format ``cls``) with the field at ``dotted`` set to ``value``.

    ``dotted`` is a field path as errors spell it (``controller.gains.kp[2]``, ``faults[0].at``).
    A mapping value merges into the field's mapping (:func:`merge`); anything else replaces it.
    The result is not validated: pass it to :func:`build`.

    Raises:
        ConfigError: no such field, an index into a field that is not a list, or out of range.
    """
    parts = _parse_path(dotted)
    if not parts:
        _fail(
            f"not a field path: {dotted!r}; use dotted field names with optional [index], "
            "e.g. controller.gains.kp[2]",
            source,
            "",
        )
    return _assign(data, cls, parts, value, "", source)


def _assign(
    node: Any, tp: Any, parts: list[str | int], value: Any, done: str, source: str | None
) -> Any:
    if not parts:
        return merge(node, value)
    part, rest = parts[0], parts[1:]
    if isinstance(part, str):
        here = join(done, part)
        cls = _dataclass_of(tp)
        if cls is None:
            _fail(f"no such field: {done} is {describe(tp)}, it has no fields", source, here)
        fields = yaml_fields(cls)
        if part not in fields:
            near = difflib.get_close_matches(part, list(fields), n=1)
            hint = f"did you mean {near[0]}? " if near else ""
            _fail(
                f"no such field; {hint}valid fields {f'of {done}' if done else 'here'}: "
                f"{', '.join(fields)}",
                source,
                here,
            )
        new = dict(node) if isinstance(node, Mapping) else {}
        new[part] = _assign(new.get(part), _hints(cls)[part], rest, value, here, source)
        return new
    here = f"{done}[{part}]"
    item_tp = _item_type(tp, part)
    if item_tp is None or not isinstance(node, list | tuple):
        _fail(
            f"is not a vector: {done} is {describe(tp)} (value {_show(node)}); drop the [{part}]",
            source,
            here,
        )
    if part >= len(node):
        _fail(f"index out of range: {done} has {len(node)} elements", source, here)
    items = list(node)
    items[part] = _assign(items[part], item_tp, rest, value, here, source)
    return items


def resolve_paths(cls: type, data: Any, folder: Path) -> Any:
    """A copy of plain ``data`` with its relative path fields (:func:`path_field`) made absolute.

    Used when the data moves away from the file that wrote it (a ``base:`` file merged into
    another): its relative paths stay relative to its own folder.
    """
    if not isinstance(data, Mapping):
        return data
    fields, hints = yaml_fields(cls), _hints(cls)
    out = dict(data)
    for name, value in data.items():
        f = fields.get(name) if isinstance(name, str) else None
        if f is None:
            continue
        if _PATH in f.metadata:
            special = f.metadata[_PATH]
            if isinstance(value, str) and value and value not in special:
                if not Path(value).is_absolute():
                    out[name] = str((folder / value).resolve())
            continue
        sub = _dataclass_of(hints[name])
        if sub is not None:
            out[name] = resolve_paths(sub, value, folder)
            continue
        item = _item_type(hints[name], 0)
        item_cls = _dataclass_of(item) if item is not None else None
        if item_cls is not None and isinstance(value, list | tuple):
            out[name] = [resolve_paths(item_cls, v, folder) for v in value]
    return out


def to_plain(obj: Any) -> Any:
    """A format instance as plain data (mappings, lists, scalars) that :func:`build` reads back."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {name: to_plain(getattr(obj, name)) for name in yaml_fields(type(obj))}
    if isinstance(obj, tuple | list):
        return [to_plain(x) for x in obj]
    if isinstance(obj, Mapping):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


def attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` entries of a dataclass's Google-style docstring."""
    doc = inspect.cleandoc(cls.__doc__ or "").splitlines()
    out: dict[str, str] = {}
    in_attrs, current = False, None
    for line in doc:
        stripped = line.strip()
        if stripped == "Attributes:":
            in_attrs = True
            continue
        if not in_attrs or not stripped:
            continue
        indent = len(line) - len(line.lstrip())
        if indent <= 4 and ":" in stripped and not stripped.startswith("``"):
            name, _, text = stripped.partition(":")
            current = name.strip()
            out[current] = text.strip()
        elif current is not None:
            out[current] += " " + stripped
    return out
