"""One shape for every plug-in table: a name maps to a target that is imported on first use.

Back-ends, trackers, samplers, depth sources, estimators, exports and dataset kinds are each a ``Registry``.
A target is given as ``"package.module:attribute"`` (imported when first asked for, so an optional
dependency such as bpy costs nothing unused) or as the object itself. A package above the registry's owner
adds its own entries with ``register`` (the VIO adds its depth source to sim's table), so the owner never
imports it. An unknown name ends in the one message every table gives:
``unknown <kind> 'y'; expected one of a, b, c``.
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Iterator
from typing import Any, Generic, TypeVar

from visynth.base.errors import InputError

T = TypeVar("T")


class Registry(Generic[T]):
    """``kind``: what the names are (it starts the error message, e.g. "renderer"). ``plugins``: an entry-point
    group (``[project.entry-points."<group>"]`` in pyproject.toml) whose entries join the table, by their path,
    the first time it is read: so a package above the owner is found in any process, whether or not it has been
    imported there (a spawned worker, a script that imports only the owner)."""

    def __init__(self, kind: str, entries: dict[str, str | T] | None = None, plugins: str | None = None):
        self.kind = kind
        self._entries: dict[str, str | T] = {}
        self._loaded: dict[str, T] = {}
        self._plugins = plugins
        for name, target in (entries or {}).items():
            self.register(name, target)

    def _load_plugins(self) -> None:
        if self._plugins is None:
            return
        group, self._plugins = self._plugins, None  # once
        for ep in importlib.metadata.entry_points(group=group):
            self.register(ep.name, ep.value)

    def register(self, name: str, target: str | T) -> None:
        if name in self._entries and self._entries[name] != target:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._entries[name] = target

    def check(self, name: str, where: str | None = None) -> str:
        """``name`` itself, or InputError when it is not registered (nothing is imported). ``where`` (the flag,
        setting or file the name came from) starts the message: ``--renderer: unknown renderer 'y'; ...``."""
        self._load_plugins()
        if name not in self._entries:
            message = f"unknown {self.kind} {name!r}; expected one of {', '.join(self._entries)}"
            raise InputError(f"{where}: {message}" if where else message)
        return name

    def get(self, name: str) -> T:
        """The target registered as ``name``, imported now if it was given by its path. A target whose module
        cannot be imported (an optional dependency that is not installed) is an InputError that says so."""
        target = self._entries[self.check(name)]
        if not isinstance(target, str):
            return target
        if name in self._loaded:
            return self._loaded[name]
        module_name, _, attribute = target.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as e:
            if (e.name or "").partition(".")[0] == "visynth":
                raise  # one of our own modules is missing: a packaging bug, not the user's input
            raise InputError(f"{self.kind} {name!r} is not available: {e}") from None
        value = getattr(module, attribute) if attribute else module
        self._loaded[name] = value
        return value

    def names(self) -> tuple[str, ...]:
        self._load_plugins()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        self._load_plugins()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"


def describe(registry: Registry[Any]) -> str:
    """The names, for help texts: ``a|b|c``."""
    return "|".join(registry.names())
