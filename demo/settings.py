"""`visynth demo`'s settings and folder: the profiles (demo/profiles/*.yaml, package data), the sparse recipes and
test sets, ``DemoConfig`` (what the results depend on) and ``Demo`` (the paths of one run). The pipeline and the
report both read a run through this module, so the report imports nothing from the pipeline."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from visynth.base.errors import InputError
from visynth.base.io import read_yaml_mapping
from visynth.base.threads import available_cpus
from visynth.sim.dataset.manifest import load_manifest

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
PROFILES = ("full", "quick", "tiny")
DEMO_FILE = "demo.json"
METRICS_FILE = "metrics.json"


# ------------------------------------------------------------------------------------------- settings


def _merge(base: Mapping, override: Mapping) -> dict:
    """``override`` deep-merged onto ``base`` (mappings merge key by key; anything else replaces)."""
    out = dict(base)
    for key, value in override.items():
        out[key] = (
            _merge(base[key], value) if isinstance(value, Mapping) and isinstance(base.get(key), Mapping) else value
        )
    return out


def load_profile(name: str) -> dict:
    """A profile's settings, with its ``base`` profile merged underneath."""
    if name not in PROFILES:
        raise InputError(f"demo profile {name!r} is unknown; expected one of {', '.join(PROFILES)}")
    mapping = read_yaml_mapping(PROFILE_DIR / f"{name}.yaml", "demo profile")
    base = mapping.pop("base", None)
    return _merge(load_profile(base), mapping) if base else mapping


@dataclass(frozen=True)
class SparseRecipe:
    """A stored sparse set made with `visynth sparsify` settings (sim.sparse.store.sparsify_sequence)."""

    pattern: str
    points: int
    source: str = "gt"
    params: dict = dataclasses.field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.pattern}_{self.points}_{self.source}"

    def command(self, sequence: str) -> str:
        return (
            f"visynth sparsify {sequence} --pattern {self.pattern} --points {self.points} --source {self.source} "
            f"--params PARAMS.yaml  # pattern_params: {json.dumps(self.params)}"
        )


@dataclass(frozen=True)
class TestSet:
    """One evaluation condition: a built dataset's test split with one sparse set."""

    key: str
    title: str
    dataset: str  # data | blender
    sparse: str  # a SparseRecipe key
    condition: str


TEST_SETS = (
    TestSet(
        "training_condition",
        "held-out scenes, training condition",
        "data",
        "vins",
        "training condition (MuJoCo renders, VINS-style points with ground-truth depth)",
    ),
    TestSet(
        "sparsity_shift",
        "held-out scenes, sparsity shift",
        "data",
        "xivo",
        "sparsity shift (XIVO-style FAST corners on texture, depth from the VIO's poses and landmarks: VOID's recipe)",
    ),
    TestSet(
        "vio_shift",
        "held-out scenes, VIO sparse depth",
        "data",
        "vio",
        "sparsity shift from a real estimator (VINS-style tracks; depth from the GTSAM fixed-lag VIO: its landmarks "
        "and the other tracks triangulated from its own poses)",
    ),
    TestSet(
        "renderer_shift",
        "held-out scenes, renderer shift",
        "blender",
        "vins",
        "renderer shift (new scenes path-traced by Blender/Cycles at low samples, VINS-style points)",
    ),
)


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    profile: str = "full"
    seed: int = 0
    mono: str = "simulated"
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise InputError(f"demo profile {self.profile!r} is unknown; expected one of {', '.join(PROFILES)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise InputError(f"--workers must be a positive integer, got {self.workers!r}")
        object.__setattr__(self, "out", Path(self.out).expanduser().absolute())
        if self.out.exists() and not self.out.is_dir():
            raise InputError(f"--out {self.out}: is a file; the demo writes a folder there (choose a new or empty one)")

    def identity(self, settings: Mapping) -> dict:
        """What the results depend on (workers only change the speed): a changed profile file counts too."""
        digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
        return {"profile": self.profile, "seed": self.seed, "mono": self.mono, "settings_sha256": digest}


@dataclass
class Demo:
    """Paths and settings of one demo run."""

    config: DemoConfig
    settings: dict

    @classmethod
    def finished(cls, folder: Path) -> "Demo":
        """A run as DIR/demo.json keeps it (the settings it started with): what the scripts that re-score a run
        load."""
        stored = read_json(Path(folder) / DEMO_FILE, "demo settings (is this a finished demo run?)")
        i = stored["identity"]
        config = DemoConfig(out=Path(folder), profile=i["profile"], seed=i["seed"], mono=i["mono"])
        return cls(config, stored["settings"])

    @property
    def out(self) -> Path:
        return self.config.out

    def path(self, *parts: str) -> Path:
        return self.out.joinpath(*parts)

    def rel(self, path: Path) -> str:
        """A path inside DIR as the stage records keep it (relative, so a moved DIR still resumes)."""
        return Path(path).relative_to(self.out).as_posix()

    def train_seeds(self) -> list[int]:
        """The training seeds: the demo's seed and the next ones, ``train_seeds`` of them (the headline is their
        mean +- sd)."""
        count = self.settings.get("train_seeds", 1)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(f"demo profile {self.config.profile}: train_seeds must be a positive integer")
        return [self.config.seed + k for k in range(count)]

    def train_mix(self) -> list[str]:
        """The sparse recipes (keys of ``sparse``) the SML trains on, one drawn per sample."""
        mix = list(self.settings.get("train_on") or ["vins"])
        unknown = [k for k in mix if k not in self.settings["sparse"]]
        if unknown:
            raise InputError(f"demo profile {self.config.profile}: train_on names unknown sparse recipes {unknown}")
        return mix

    def eval_dir(self, key: str, seed: int) -> Path:
        return self.path("eval", key, f"seed{seed}")

    def dataset_dir(self, name: str) -> Path:
        return self.path("data", name)

    def config_file(self, name: str) -> Path:
        return self.path("configs", f"{name}.yaml")

    def recipes(self) -> dict[str, SparseRecipe]:
        out = {}
        for key, value in self.settings["sparse"].items():
            try:
                out[key] = SparseRecipe(**value)
            except TypeError as error:
                raise InputError(f"demo profile {self.config.profile}: sparse.{key}: {error}") from None
        return out

    def processes(self) -> int:
        """Jobs run at once in the sparse, train and eval stages, one torch thread each: ``--workers`` if given,
        else every CPU this process may use (base.threads)."""
        return self.config.workers or available_cpus()

    def train_processes(self) -> int:
        """Trainings run at once: ``processes()``, except that without ``--workers`` seeds that outnumber the CPUs
        all run at once, one thread each (the same threads, so the same numbers): 3 seeds on 2 cores then take 1.5
        trainings' time instead of two rounds, the second with a core idle."""
        if self.config.workers:
            return self.config.workers
        return max(self.processes(), len(self.train_seeds()))

    def mono(self, draw: int | None = None) -> str:
        """The `--mono` spec of a stage: a bare ``simulated`` gets the profile's stand-in error model, drawn from
        ``draw`` (default: the demo's seed). Training draws it from the demo's seed; eval scores training seed k's
        checkpoint under draw k, so the seeds' spread holds the draw's, which moves a held-out scene's gain as much
        as the scene does (docs/demo.md, *The stand-in's draw*). An explicit spec is used as given."""
        errors = self.settings.get("stand_in_errors") or {}
        if self.config.mono != "simulated" or not errors:
            return self.config.mono
        seed = self.config.seed if draw is None else draw
        return f"simulated:{seed}:" + ",".join(f"{k}={v}" for k, v in errors.items())

    def identity(self) -> dict:
        return self.config.identity(self.settings)

    def test_sets(self) -> list[TestSet]:
        return [t for t in TEST_SETS if t.dataset != "blender" or blender_available()]


def blender_available() -> bool:
    return importlib.util.find_spec("bpy") is not None


# ------------------------------------------------------------------------------------------- stages


def read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except (OSError, json.JSONDecodeError) as error:
        raise InputError(f"{path}: {what} is unreadable ({error})") from None


def sequences_of(demo: Demo, dataset: str, split: str | None = None) -> list[Path]:
    root = demo.dataset_dir(dataset)
    manifest = load_manifest(root)
    return [r.path(root) for r in manifest.sequences if r.status == "complete" and (split is None or r.split == split)]
