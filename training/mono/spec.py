"""The estimator registry and the ``--mono NAME[:VALUE]`` grammar.

``ESTIMATORS`` maps each NAME to a ``MonoKind``: the estimator class (imported on first use, so naming the
stand-in imports no torch), and which option VALUE fills. The grammar (`visynth eval`, `visynth infer`, the
studies) and a config's ``mono: {name, options}`` both become a ``MonoChoice``; ``make_estimator`` builds one by
name. Adding a kind is one entry in ``ESTIMATORS``.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.training.mono.estimator import MonoEstimator


@dataclass(frozen=True)
class MonoKind:
    """One NAME of the ``--mono NAME[:VALUE]`` grammar: its estimator, the option VALUE fills, and how it is read."""

    estimator: str  # "module:Class", imported when the first one is built
    option: str
    what: str  # what VALUE is, for messages
    path: bool = True  # VALUE names a file or folder: it must exist, and is stored absolute
    required: bool = True  # simulated's seed may be left out
    on_device: bool = False  # a network: it runs on the device the SML runs on
    runtimes: bool = False  # a network visynth builds: --runtime onnx runs it on ONNX Runtime (training.onnx)

    def estimator_class(self) -> type[MonoEstimator]:
        module, _, name = self.estimator.partition(":")
        return getattr(importlib.import_module(module), name)


_PACKAGE = "visynth.training.mono"
ESTIMATORS: Registry[MonoKind] = Registry(
    "monocular estimator",
    {
        "simulated": MonoKind(
            f"{_PACKAGE}.simulated:SimulatedEstimator", "seed", "an integer seed", path=False, required=False
        ),
        "midas_small": MonoKind(
            f"{_PACKAGE}.midas_small:MidasSmallEstimator",
            "weights",
            "a midas_v21_small_256.pt file",
            on_device=True,
            runtimes=True,
        ),
        "visynth": MonoKind(
            f"{_PACKAGE}.trained:VisynthMonoEstimator",
            "weights",
            "a `visynth train-mono` checkpoint (or the .onnx `visynth export-model` made of one)",
            on_device=True,
            runtimes=True,
        ),
        "precomputed": MonoKind(f"{_PACKAGE}.precomputed:PrecomputedEstimator", "folder", "a folder of depth maps"),
        "hf": MonoKind(f"{_PACKAGE}.hf:HFEstimator", "folder", "a Hugging Face model folder", on_device=True),
    },
)


def make_estimator(name: str, **options) -> MonoEstimator:
    """Build a monocular estimator by name with its options (e.g. weights=..., folder=..., seed=...)."""
    estimator = ESTIMATORS.get(name).estimator_class()
    try:
        return estimator(**options)
    except TypeError as error:
        message = re.sub(r"^\w+\.__init__\(\) ", "", str(error))
        raise InputError(f"monocular estimator {name!r}: {message}") from None


def mono_grammar() -> str:
    return " | ".join(
        name + ("[:SEED]" if not k.required else f":{k.option.upper()}")
        for name, k in ((name, ESTIMATORS.get(name)) for name in ESTIMATORS)
    )


def _error_settings(text: str, errors_text: str) -> dict:
    """``KEY=NUMBER,...`` -> {KEY: number} (the stand-in's SimulatedErrors fields)."""
    out = {}
    for item in filter(None, errors_text.split(",")):
        key, eq, number = item.partition("=")
        try:
            value = yaml.safe_load(number)
        except yaml.YAMLError:
            value = None
        if not eq or isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(
                f"--mono {text!r}: stand-in errors are KEY=NUMBER pairs, e.g. "
                "simulated:0:scale_field=0.15,object_push=0.15"
            )
        out[key] = value
    return out


@dataclass(frozen=True)
class MonoChoice:
    """A monocular estimator by name with its options: ``parse('midas_small:weights.pt')`` or a config's
    ``{name, options}``; ``build`` makes it."""

    name: str = "simulated"
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        ESTIMATORS.check(self.name)
        if not isinstance(self.options, Mapping):
            raise InputError(f"mono: options must be a mapping, got {self.options!r}")
        object.__setattr__(self, "options", dict(self.options))

    @classmethod
    def parse(cls, text: str, seed: int | None = None) -> "MonoChoice":
        """``--mono NAME[:VALUE]``; ``seed`` is simulated's seed when the text gives none."""
        name, sep, value = str(text).partition(":")
        if name not in ESTIMATORS:
            raise InputError(f"--mono {text!r}: expected {mono_grammar()}")
        kind = ESTIMATORS.get(name)
        if not value:
            if kind.required:
                raise InputError(f"--mono {text!r}: {name} needs {kind.what}: --mono {name}:{kind.option.upper()}")
            return cls(name, {kind.option: seed} if seed is not None else {})
        if not kind.path:
            # simulated:SEED[:KEY=VALUE,...]: the stand-in's error model, SimulatedErrors fields (numbers).
            seed_text, _, errors_text = value.partition(":")
            if seed_text and not seed_text.isdigit():
                raise InputError(f"--mono {text!r}: the value after '{name}:' must be {kind.what}, e.g. {name}:3")
            options = {kind.option: int(seed_text)} if seed_text else ({kind.option: seed} if seed is not None else {})
            options.update(_error_settings(text, errors_text))
            choice = cls(name, options)
            choice.build()  # an unknown or invalid error setting fails here
            return choice
        path = Path(value).expanduser()
        if not path.exists():
            raise InputError(f"--mono {text!r}: {path} does not exist (expected {kind.what})")
        return cls(name, {kind.option: str(path.resolve())})

    @property
    def text(self) -> str:
        kind = ESTIMATORS.get(self.name)
        value = self.options.get(kind.option)
        errors = ",".join(f"{k}={v}" for k, v in self.options.items() if k != kind.option)
        if self.name == "simulated" and errors:
            return f"{self.name}:{'' if value is None else value}:{errors}"
        return self.name if value is None else f"{self.name}:{value}"

    def resolved(self, seed: int) -> "MonoChoice":
        """Paths made absolute; the stand-in seeded with ``seed`` unless it has its own."""
        options = dict(self.options)
        for key in ("weights", "folder"):
            if options.get(key) is not None:
                options[key] = str(Path(options[key]).expanduser().resolve())
        if self.name == "simulated":
            options.setdefault("seed", seed)
        return MonoChoice(self.name, options)

    def draw(self, k: int) -> "MonoChoice":
        """The stand-in's k-th draw of its errors: its seed plus k (draw 0 is this choice itself). Only the stand-in
        has draws; call on a resolved choice."""
        if self.name != "simulated":
            raise InputError(f"monocular estimator {self.name!r}: only the stand-in (simulated) has draws")
        return MonoChoice(self.name, {**self.options, "seed": int(self.options["seed"]) + k})

    def build(self, device: str | None = None, runtime: str | None = None) -> MonoEstimator:
        """The estimator; ``runtime`` (training.onnx.RUNTIMES) is what runs a network visynth builds (midas_small,
        visynth): ONNX Runtime on the CPU for "onnx"; the others (the stand-in, precomputed maps, a Hugging Face
        model) are not affected."""
        options = dict(self.options)
        kind = ESTIMATORS.get(self.name)
        if runtime is not None and kind.runtimes:
            options.setdefault("runtime", runtime)
            if runtime == "onnx":
                device = "cpu"  # ONNX Runtime's CPU provider
        if device is not None and kind.on_device:
            options.setdefault("device", device)
        return make_estimator(self.name, **options)
