"""The one typed loader of settings: a mapping of plain YAML values -> a frozen dataclass.

Every source of settings goes through it: a training YAML (``training.train_config``), the
node's parameters (``fmvnet_core.runtime.parameters``), the sensor and driver profiles of
``config/`` (:mod:`.sensors`) and a model's pipeline metadata (``projection.pipeline``). Each value is
checked against its field's type (:func:`typed`; a ``Literal`` field's type is its choices), then
against its range and how the values go together (:func:`require` and its forms, in the
dataclass's ``__post_init__`` or the caller; :func:`require_literals` checks the choices of an
instance made in code, which the loader does not see); every
mistake is one :class:`~fmvnet_core.errors.ConfigError` that names the setting as
``section.key`` (``optim.epochs``, ``hdl64e.num_rings``, ``parameter threads``) and says what it
must be: ``WHERE must be WHAT, got VALUE``. Whoever reads a file adds its name
(:meth:`ConfigError.located`).
"""

from __future__ import annotations

import array
import difflib
import types
from collections.abc import Iterable, Mapping
from dataclasses import MISSING, fields, is_dataclass
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from ..errors import ConfigError

Settings = TypeVar("Settings")


def require(ok: bool, where: str, what: str, value: object) -> None:
    """A :class:`ConfigError` ``WHERE must be WHAT, got VALUE`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{where} must be {what}, got {value!r}")


def require_choice(value: object, choices: Iterable[object], where: str) -> None:
    """``value`` is one of ``choices``."""
    choices = tuple(choices)
    require(value in choices, where, f"one of {', '.join(str(c) for c in choices)}", value)


def require_range(value: float, low: float, high: float, where: str) -> None:
    """``low <= value <= high``."""
    require(low <= value <= high, where, f"in [{low:g}, {high:g}]", value)


def require_literals(settings: object, section: str) -> None:
    """Every ``Literal`` field of the dataclass instance ``settings`` holds one of its choices, for
    instances made in code (a constructor, ``dataclasses.replace``), which :func:`load` does not see."""
    for name, hint in get_type_hints(type(settings)).items():
        if get_origin(hint) is Literal:
            require_choice(getattr(settings, name), get_args(hint), f"{section}.{name}")


def load(cls: type[Settings], values: object, section: str, label: str = "") -> Settings:
    """``cls`` (a dataclass) from the mapping ``values`` (None: every field's default).

    Each key must be a field of ``cls`` and each field without a default given; each value is
    :func:`typed` by its field's annotation, then ``cls`` checks ranges and how the values go
    together (its ``__post_init__``). Errors name ``LABEL SECTION.KEY`` (``label`` says which
    kind of settings, e.g. ``"training config: "``).
    """
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise ConfigError(f"{label}section {section} must be a mapping of keys, got {values!r}")
    assert is_dataclass(cls), f"{cls} is not a dataclass"
    section_fields = [f for f in fields(cls) if f.init]
    known = [f.name for f in section_fields]
    unknown = sorted(str(key) for key in set(values) - set(known))
    if unknown:
        near = [difflib.get_close_matches(key, known, n=1) for key in unknown]
        guesses = "".join(f"; {key}: did you mean {match[0]}?" for key, match in zip(unknown, near) if match)
        raise ConfigError(
            f"{label}unknown keys in {section}: {unknown} ({', '.join(f'{section}.{k}' for k in unknown)}); "
            f"known: {', '.join(known)}{guesses}"
        )
    missing = [
        f"{section}.{f.name}" for f in section_fields
        if f.name not in values and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise ConfigError(f"{label}{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} required")
    hints = get_type_hints(cls)
    return cls(**{key: typed(value, hints[key], f"{label}{section}.{key}") for key, value in values.items()})


def typed(value: object, hint: Any, where: str) -> Any:
    """``value`` as the type ``hint`` (a tuple for a list, a float for an int), or a
    :class:`ConfigError` ``WHERE must be ..., got VALUE``."""
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return typed(value, option, where)
            except ConfigError:
                continue
    elif hint is Any:
        return value
    elif origin is Literal:  # True == 1: a choice matches only a value of its own type
        if any(value == choice and type(value) is type(choice) for choice in args):
            return value
    elif isinstance(hint, type) and is_dataclass(hint):  # a nested section
        return value if isinstance(value, hint) else load(hint, value, where)
    elif hint is bool or hint is str:
        if isinstance(value, hint):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads an exponent without a dot (1e-3) as text
            try:
                return float(value)
            except ValueError:
                pass
    elif origin is dict:
        if isinstance(value, dict):
            key_hint, value_hint = args or (Any, Any)
            return {typed(k, key_hint, f"{where} key"): typed(v, value_hint, f"{where}.{k}") for k, v in value.items()}
    elif origin is tuple:
        if isinstance(value, (list, tuple, array.array)):  # rclpy gives number arrays as array.array
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(typed(item, args[0], f"{where}[{i}]") for i, item in enumerate(value))
            if len(value) == len(args):
                return tuple(typed(item, arg, f"{where}[{i}]") for i, (item, arg) in enumerate(zip(value, args)))
    else:
        raise TypeError(f"{where}: no rule for settings of type {hint}")
    raise ConfigError(f"{where} must be {describe(hint)}, got {value!r}")


def describe(hint: Any) -> str:
    """What a value of type ``hint`` looks like in YAML, for error messages."""
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join(describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list, each item {describe(args[0])}"
        return f"a list of {len(args)} ({', '.join(describe(a) for a in args)})"
    if origin is dict:
        return "a mapping"
    if origin is Literal:
        return f"one of {', '.join(str(choice) for choice in args)}"
    names = {type(None): "null", bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    return names.get(hint, str(hint))
