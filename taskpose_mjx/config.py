"""Strict construction of frozen config dataclasses from plain mappings (resolved Hydra nodes)."""

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def from_dict(cls: type[T], d: Mapping[str, Any], section: str) -> T:
    """Builds `cls(**d)`, refusing keys that are not fields of `cls`.

    Values follow the fields' type hints: a mapping for a dataclass-typed field is built the same
    way (its section named after the field), a list for a tuple-typed field becomes a tuple (of
    converted items), and an integer for a float field a float. Missing fields take their defaults.

    Args:
      cls: a dataclass.
      d: its field values.
      section: the config section's name, for the messages.

    Raises:
      ValueError: naming the unknown keys, or the dataclass's own complaint about a value.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"the {section} config must be a mapping, got {d!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"unknown {section} config keys: {unknown}")
    hints = typing.get_type_hints(cls)
    values = {k: _convert(hints[k], v, k) for k, v in d.items()}
    try:
        return cls(**values)
    except TypeError as e:
        raise ValueError(f"bad {section} config: {e}") from None


def _convert(hint: Any, value: Any, name: str) -> Any:
    if dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
        return from_dict(hint, value, name)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):  # e.g. `str | None`: the first type that fits
        for arg in args:
            if arg is not type(None):
                return _convert(arg, value, name)
    if origin is tuple and isinstance(value, list | tuple):
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, name) for v in value)
        if len(args) == len(value):
            return tuple(_convert(a, v, name) for a, v in zip(args, value, strict=True))
        return tuple(value)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


TASK_SECTIONS = ("task", "object", "gripper", "sim")


def check_task_sections(d: Mapping[str, Any], task: str) -> None:
    """Refuses a task config whose top-level keys are not `TASK_SECTIONS`, or that lacks `object`.

    Raises:
      ValueError: naming the unknown keys or the missing section.
    """
    unknown = sorted(set(d) - set(TASK_SECTIONS))
    if unknown:
        raise ValueError(f"unknown {task} config keys: {unknown}")
    if "object" not in d:
        raise ValueError(f"{task} config needs an 'object' section")
