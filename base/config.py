"""The one strict config loader: a mapping (from YAML, JSON or flags) -> a validated dataclass.

Unknown keys are refused with the list of known ones (a typo must never be silently ignored); a dataclass's
own ``__post_init__`` does the value checks. ``config_keys`` lists a config's keys, so a command line's flags
and a config file's keys come from the one place, the dataclass.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from typing import Any, TypeVar

from visynth.base.errors import InputError

T = TypeVar("T")


def config_keys(cls: type) -> list[str]:
    """The keys a config dataclass accepts, in declaration order."""
    return [f.name for f in dataclasses.fields(cls) if f.init]


def flag_values(target: Any, args: Any) -> dict[str, Any]:
    """The parsed command-line flags (an argparse Namespace) named like ``target``'s config keys (a config
    dataclass) or its keyword-only parameters (a function), as they are."""
    if dataclasses.is_dataclass(target):
        names = config_keys(target)
    else:
        names = [p.name for p in inspect.signature(target).parameters.values() if p.kind is p.KEYWORD_ONLY]
    return {k: getattr(args, k) for k in names if hasattr(args, k)}


def dataclass_from_mapping(cls: type[T], mapping: Mapping[str, Any] | None, where: str, **overrides: Any) -> T:
    """Build ``cls`` from ``mapping`` (plus ``overrides``, which win), refusing unknown keys.

    ``where`` names the source in messages (a file path, "sparse settings", ...). A missing required key or a
    value the dataclass rejects ends in one ``InputError`` naming ``where``."""
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, Mapping):
        raise InputError(f"{where}: expected a mapping of settings, got {type(mapping).__name__}")
    known = config_keys(cls)
    unknown = sorted(set(mapping) - set(known))
    if unknown:
        raise InputError(f"{where}: unknown key(s) {unknown}; known: {known}")
    values = {**mapping, **{k: v for k, v in overrides.items() if v is not None}}
    try:
        return cls(**values)
    except TypeError as e:  # a required key is missing
        raise InputError(f"{where}: {e}") from None
    except InputError as e:
        msg = str(e)
        raise InputError(msg if msg.startswith(where) else f"{where}: {msg}") from None
