"""Typed values from plain data, checked against the field types of a dataclass.

One converter for every way a value comes in: a scenario file (YAML), the command line, a ROS
parameter file or a ``ros2 param set``. The field's annotation is the schema:

- ``float``: a finite number (an int is taken; a bool is not);
- ``int``: an integer in the range of a ROS integer parameter (int64);
- ``bool``, ``str``: exactly that (a string without NUL characters);
- ``tuple[float, float, float]``: a sequence of exactly that many values, each converted;
  ``tuple[X, ...]``: any number of them;
- ``X | None``: null, or an X;
- a dataclass: a mapping with only its fields (each converted), required fields present;
- ``dict[str, ...]``: a mapping with string keys (the values are checked where they are used).

Every refusal is a :class:`SchemaError` whose text starts with the key path (``gains.ppc.k1:
expected a number, got [1, 2, 3]``); values are shown shortened, so a huge or self-similar input
(a YAML alias bomb) costs nothing to report. Ranges that depend on meaning (> 0, in (0, 1)) are
checked by the dataclasses themselves (``__post_init__``) and by the scenario loader.
"""
from __future__ import annotations

import array
import dataclasses
import math
import reprlib
import types
import typing

INT64_MIN, INT64_MAX = -(1 << 63), (1 << 63) - 1

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60
_short.maxlist = _short.maxtuple = _short.maxdict = 4
_short.maxlevel = 2


class SchemaError(ValueError):
    """A value refused by :func:`convert`; str() is one line starting with the key path."""


def show(value: object) -> str:
    """A short, bounded repr of ``value`` for an error message."""
    return _short.repr(value)


def _sequence(value: object) -> bool:
    if isinstance(value, (list, tuple, array.array)):
        return True
    return type(value).__module__ == "numpy" and getattr(value, "ndim", None) == 1


def is_number(value: object) -> bool:
    """Whether ``value`` is a real number: a float or an int (not a bool), or numpy's real
    scalar or 0-d array; never a string."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    return type(value).__module__ == "numpy" and hasattr(value, "dtype") and getattr(
        value, "ndim", 1) == 0 and value.dtype.kind in "iuf"


def convert(value: object, tp: object, path: str) -> object:
    """``value`` as type ``tp`` (see the module docstring), or SchemaError naming ``path``."""
    where = f"{path}: " if path else ""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return convert(value, inner[0], path)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SchemaError(f"{where}expected a mapping, got {show(value)}")
        return from_dict(tp, value, path)  # type: ignore[arg-type]
    if origin is tuple:
        args = typing.get_args(tp)
        if not _sequence(value):
            raise SchemaError(f"{where}expected a list, got {show(value)}")
        items = list(value)  # type: ignore[arg-type]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(items))
        if len(items) != len(args):
            raise SchemaError(f"{where}expected a list of {len(args)} values, got {len(items)}: "
                              f"{show(items)}")
        return tuple(convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(items, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise SchemaError(f"{where}expected a mapping, got {show(value)}")
        bad = [k for k in value if not isinstance(k, str)]
        if bad:
            raise SchemaError(f"{where}keys must be strings, got {show(bad[0])}")
        return dict(value)
    if tp is float:
        if not is_number(value):
            raise SchemaError(f"{where}expected a number, got {show(value)}")
        try:
            out = float(value)  # type: ignore[arg-type]
        except OverflowError:
            raise SchemaError(f"{where}must be finite, got {show(value)}") from None
        if not math.isfinite(out):
            raise SchemaError(f"{where}must be finite, got {show(value)}")
        return out
    if tp is int:
        integral = isinstance(value, int) or (
            is_number(value) and not isinstance(value, float)
            and value.dtype.kind in "iu")  # type: ignore[union-attr]
        if isinstance(value, bool) or not integral:
            raise SchemaError(f"{where}expected an integer, got {show(value)}")
        out = int(value)  # type: ignore[arg-type]
        if not INT64_MIN <= out <= INT64_MAX:
            raise SchemaError(f"{where}must fit in 64 bits (|n| < 2**63), got {show(value)}")
        return out
    if tp is bool:
        if not isinstance(value, bool):
            raise SchemaError(f"{where}expected true or false, got {show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SchemaError(f"{where}expected a string, got {show(value)}")
        if "\x00" in value:
            raise SchemaError(f"{where}must not contain a NUL character")
        return value
    if tp is object:
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")


def from_dict(cls: type, data: dict, path: str = "") -> object:
    """Dataclass ``cls`` from mapping ``data``: unknown keys, missing required fields and wrong
    types are a SchemaError naming the key path; ValueErrors of ``cls`` itself (its range
    checks) come out as SchemaErrors with the path in front."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    prefix = f"{path}." if path else ""
    unknown = [k for k in data if k not in names]
    if unknown:
        raise SchemaError(f"{prefix}{show(unknown[0]).strip(chr(39))}: unknown key "
                          f"(allowed here: {', '.join(names)})")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in data:
            kwargs[f.name] = convert(data[f.name], hints[f.name], prefix + f.name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise SchemaError(f"{prefix}{f.name}: required key is missing")
    try:
        return cls(**kwargs)
    except SchemaError:
        raise
    except ValueError as err:
        raise SchemaError(f"{path}: {err}" if path else str(err)) from None


def fields_of(cls: type) -> dict[str, object]:
    """Field name -> annotated type of dataclass ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def check_parameters(node: str, spec: dict[str, tuple[object, str]],
                     values: dict[str, object]) -> dict[str, object]:
    """``values`` checked against a node's parameter ``spec`` (name -> (default, description)):
    each name declared, each value of its default's ROS type (a list: as long as the default,
    of floats). Returns ``values``; a mismatch is a SchemaError naming ``node.name`` (it means
    a builder and a node disagree, so it is refused before anything starts)."""
    for name, value in values.items():
        if name not in spec:
            raise SchemaError(f"{node}.{name}: not a parameter of {node}")
        default = spec[name][0]
        ok = type(value) is type(default)
        if ok and isinstance(default, list):
            ok = len(value) == len(default) and all(type(x) is float for x in value)  # type: ignore[arg-type]
        if not ok:
            raise SchemaError(f"{node}.{name}: expected {show(default)}'s type, got {show(value)}")
    return values
