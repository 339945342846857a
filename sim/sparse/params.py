"""Settings dataclasses from plain mappings (settings files, CLI), with errors that name the setting."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError

P = TypeVar("P")


def params_from(cls: type[P], value: P | Mapping[str, Any] | None, where: str) -> P:
    """``value`` as an instance of the settings dataclass ``cls``: an instance, a mapping of its fields, or None."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise InputError(f"{where}: expected a mapping of settings or {cls.__name__}, got {type(value).__name__}")
    return dataclass_from_mapping(cls, value, where)


@dataclass(frozen=True)
class ParamsFile:
    """A ``visynth sparsify --params`` file: the pattern's and the depth source's settings (checked later,
    by the pattern's and the source's own dataclasses)."""

    pattern_params: dict | None = None
    source_params: dict | None = None


def params_dict(params: Any) -> dict[str, Any]:
    """A settings dataclass as a JSON-ready dict."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in dataclasses.asdict(params).items()}


def require_int(where: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{where} must be an integer >= {minimum}, got {value!r}")


def require_float(
    where: str, value: Any, minimum: float = 0.0, *, strict: bool = False, maximum: float | None = None
) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not np.isfinite(value)
    ):
        raise InputError(f"{where} must be a finite number, got {value!r}")
    if value < minimum or (strict and value == minimum):
        raise InputError(f"{where} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise InputError(f"{where} must be <= {maximum}, got {value!r}")
