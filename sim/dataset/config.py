"""The dataset config: scene families and counts, motions, renderers, IMU presets, sparse specs, one root seed.

A YAML file (see ``presets/``) maps onto ``DatasetConfig``; every key is checked, so a typo is an
``InputError`` naming the file and the key. Settings that vary per family live in ``families``; settings
shared by every sequence (frames, fps, image size, quality) sit at the top level, and ``generate:`` (top level
or per family) passes any other ``sim.generate.GenerateConfig`` key (fx, gl, samples, clearance, imu_rate...)
through unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from visynth.base.checks import positive_int
from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import read_yaml_mapping
from visynth.imu_synth.params import load_imu_params
from visynth.imu_synth.params import preset_names as imu_presets
from visynth.scenes.families import FAMILIES
from visynth.sim.dataset.camera import CameraDistribution
from visynth.sim.generate import GenerateConfig
from visynth.sim.motion import GENERATORS
from visynth.sim.render.base import BACKENDS, QUALITIES
from visynth.sim.sparse.store import check_recipe

# GenerateConfig keys the dataset sets itself; the rest may be passed through ``generate:``.
MANAGED_KEYS = frozenset(
    {
        "preset",
        "trajectory",
        "seed",
        "renderer",
        "imu",
        "sparse",
        "meshes",
        "frames",
        "fps",
        "width",
        "height",
        "quality",
        "trajectory_file",
    }
)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")  # safe as a folder name


def _preset_files():
    # Package data (pyproject's package-data), found through the import system: a source checkout and an
    # installed wheel both have it; setuptools installs packages as folders, so these are real files.
    return resources.files("visynth.sim.dataset").joinpath("presets")


def preset_names() -> list[str]:
    return sorted(p.name.removesuffix(".yaml") for p in _preset_files().iterdir() if p.name.endswith(".yaml"))


def preset_path(name: str) -> Path:
    if name not in preset_names():
        raise InputError(f"--preset {name!r} is unknown; expected one of {', '.join(preset_names())}")
    return Path(str(_preset_files().joinpath(f"{name}.yaml")))


def generate_fields() -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(GenerateConfig))


def _strings(value: Any, where: str) -> tuple[str, ...]:
    """A string or a list of strings -> a tuple of strings."""
    if value is None:
        return ()
    if isinstance(value, str):
        return (value,)
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
        raise InputError(f"{where}: expected a list of names, got {value!r}")
    return tuple(value)


def _generate_overrides(value: Any, where: str) -> tuple[tuple[str, Any], ...]:
    if value is None:
        return ()
    if not isinstance(value, dict):
        raise InputError(f"{where}: expected a mapping of generate settings, got {value!r}")
    allowed = generate_fields() - MANAGED_KEYS
    bad = sorted(set(value) - allowed)
    if bad:
        raise InputError(
            f"{where}: {bad} cannot be set here; expected some of {sorted(allowed)} "
            f"(the dataset sets {sorted(MANAGED_KEYS & generate_fields())} itself)"
        )
    return tuple(sorted(value.items()))


@dataclass(frozen=True)
class FamilySpec:
    """One entry of ``families``: ``scenes`` seeded scenes of a scene family, each recorded once per
    trajectory type and renderer. ``imu``: one preset per sequence, a seeded choice among those listed
    (empty: no IMU). ``sparse``: every spec is written into every sequence."""

    family: str
    scenes: int
    name: str = ""  # the scene-id prefix; default: the family
    trajectories: tuple[str, ...] = ("handheld",)
    renderers: tuple[str, ...] = ("mujoco",)
    imu: tuple[str, ...] = ()
    sparse: tuple[str, ...] = ()
    meshes: tuple[str, ...] = ()  # extra mesh files placed in every scene of this family
    generate: tuple[tuple[str, Any], ...] = ()
    camera: Any = None  # sim.dataset.camera.CameraDistribution (hfov, resolution, realism drawn per sequence)

    def __post_init__(self) -> None:
        where = f"families[{self.name or self.family}]"
        if self.family not in FAMILIES:
            raise InputError(f"{where}: family {self.family!r} is unknown; expected one of {', '.join(FAMILIES)}")
        object.__setattr__(self, "name", self.name or self.family)
        if not _NAME.match(self.name):
            raise InputError(f"{where}: name {self.name!r} must be letters, digits, '_' or '-' (it names folders)")
        positive_int(self.scenes, f"{where}: scenes")
        for key, known in (("trajectories", GENERATORS), ("renderers", tuple(BACKENDS))):
            values = _strings(getattr(self, key), f"{where}: {key}")
            if not values:
                raise InputError(f"{where}: {key} must list at least one of {', '.join(known)}")
            unknown = [v for v in values if v not in known]
            if unknown or len(set(values)) != len(values):
                raise InputError(f"{where}: {key} {list(values)} must be distinct names from {', '.join(known)}")
            object.__setattr__(self, key, values)
        for key in ("imu", "sparse", "meshes"):
            object.__setattr__(self, key, _strings(getattr(self, key), f"{where}: {key}"))
        # The specs and IMU parameters check themselves here, so a bad one stops the build before any render.
        for spec in self.sparse:
            try:
                check_recipe(spec)
            except InputError as e:
                raise InputError(f"{where}: sparse: {e}") from None
        for imu in self.imu:
            try:
                load_imu_params(imu)
            except InputError as e:
                raise InputError(f"{where}: imu: {e}") from None
        if isinstance(self.generate, dict):
            object.__setattr__(self, "generate", _generate_overrides(self.generate, f"{where}: generate"))
        if self.camera is not None:
            object.__setattr__(self, "camera", CameraDistribution.from_dict(self.camera, f"{where}: camera"))

    def sequence_names(self) -> list[tuple[str, str, str]]:
        """(sequence id, trajectory, renderer) for each sequence of one scene."""
        return [(f"{t}_{r}", t, r) for t in self.trajectories for r in self.renderers]


@dataclass(frozen=True)
class DatasetConfig:
    families: tuple[FamilySpec, ...]
    seed: int = 0  # the root seed: every scene and sequence seed derives from it
    frames: int = 300
    fps: float = 10.0
    width: int = 640
    height: int = 480
    quality: str = "default"
    splits: tuple[tuple[str, float], ...] = (("train", 0.8), ("val", 0.1), ("test", 0.1))
    attempts: int = 3  # tries per sequence and run before it is recorded as failed
    # Training and evaluation read every k-th frame (VOID keeps about 7-8 of the D435i's 30 a second); every
    # frame is still rendered, tracked and run through the VIO, so it does not change the files.
    keep_every: int = 1
    # ... from this frame on: a VIO's first frames are its warm-up (VOID's sequences start once XIVO tracks), so
    # a sparse source that needs tracks some frames old has fewer than 3 points there. Like keep_every, it
    # decides no file.
    skip_frames: int = 0
    generate: tuple[tuple[str, Any], ...] = ()
    camera: Any = None  # every family's camera distribution, unless the family gives its own

    def __post_init__(self) -> None:
        fams = tuple(FamilySpec(**f) if isinstance(f, dict) else f for f in self.families)
        if not fams:
            raise InputError("families: list at least one scene family")
        names = [f.name for f in fams]
        if len(set(names)) != len(names):
            raise InputError(f"families: names {names} repeat; give entries of the same family distinct `name`s")
        object.__setattr__(self, "families", fams)
        positive_int(self.seed, "seed", 0)
        for key in ("frames", "width", "height", "attempts", "keep_every"):
            positive_int(getattr(self, key), key)
        positive_int(self.skip_frames, "skip_frames", 0)
        if self.skip_frames >= self.frames:
            raise InputError(f"skip_frames: {self.skip_frames} leaves none of the {self.frames} frames; give fewer")
        if not (isinstance(self.fps, (int, float)) and not isinstance(self.fps, bool) and self.fps > 0):
            raise InputError(f"fps: expected a positive number, got {self.fps!r}")
        object.__setattr__(self, "fps", float(self.fps))
        if self.quality not in QUALITIES:
            raise InputError(f"quality: {self.quality!r} is unknown; expected one of {', '.join(QUALITIES)}")
        splits = self.splits
        if isinstance(splits, dict):
            splits = tuple(splits.items())
        if not splits or not all(
            isinstance(k, str) and _NAME.match(k) and isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0
            for k, v in splits
        ):
            raise InputError(f"splits: expected a mapping of split names to fractions >= 0, got {self.splits!r}")
        if len({k for k, _ in splits}) != len(splits) or not math.isclose(sum(v for _, v in splits), 1.0, abs_tol=1e-6):
            raise InputError(f"splits: the fractions {dict(splits)} must sum to 1 (distinct split names)")
        object.__setattr__(self, "splits", tuple((k, float(v)) for k, v in splits))
        if isinstance(self.generate, dict):
            object.__setattr__(self, "generate", _generate_overrides(self.generate, "generate"))
        if self.camera is not None:
            object.__setattr__(self, "camera", CameraDistribution.from_dict(self.camera, "camera"))

    @property
    def split_names(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.splits)

    def to_dict(self) -> dict:
        """Plain data (lists, dicts) for the manifest and the config hash."""

        def plain(obj) -> dict:
            d = {}
            for f in dataclasses.fields(obj):
                v = getattr(obj, f.name)
                if f.name in ("generate", "splits"):
                    v = dict(v)
                elif f.name == "families":
                    v = [plain(x) for x in v]
                elif f.name == "camera":
                    v = None if v is None else v.to_dict()
                elif isinstance(v, tuple):
                    v = list(v)
                d[f.name] = v
            return d

        return plain(self)

    def content_dict(self) -> dict:
        """What decides the files (the hash input): everything but the retry budget and the frames kept."""
        d = self.to_dict()
        del d["attempts"], d["keep_every"], d["skip_frames"]
        return d

    @classmethod
    def from_dict(cls, d: Any, source: str = "config", base_dir: Path | None = None) -> "DatasetConfig":
        """``base_dir``: relative mesh and imu.yaml paths are taken relative to it (the config file's folder)."""
        if not isinstance(d, dict):
            raise InputError(f"{source}: a dataset config is a mapping with a `families` list")
        fams = d.get("families")
        if not isinstance(fams, list):
            raise InputError(f"{source}: `families` must be a list of scene families")
        parsed = []
        for i, fam in enumerate(fams):
            if not isinstance(fam, dict) or "family" not in fam or "scenes" not in fam:
                raise InputError(f"{source}: families[{i}] must be a mapping with at least `family` and `scenes`")
            fam = dict(fam)
            if base_dir is not None:  # workers (Ray: on other machines) may run in another folder
                fam["meshes"] = [_relative_to(base_dir, m) for m in _strings(fam.get("meshes"), f"{source}: meshes")]
                fam["imu"] = [
                    m if m in imu_presets() else _relative_to(base_dir, m)
                    for m in _strings(fam.get("imu"), f"{source}: imu")
                ]
            parsed.append(dataclass_from_mapping(FamilySpec, fam, f"{source}: families[{i}]"))
        return dataclass_from_mapping(cls, d, source, families=tuple(parsed))


def _relative_to(base_dir: Path, path: str) -> str:
    """A path as given in a config file: relative to the file's folder, made absolute."""
    return path if Path(path).is_absolute() else str((base_dir / path).resolve())


def load_config(path: str | Path) -> DatasetConfig:
    path = Path(path)
    d = read_yaml_mapping(path, "dataset config file")
    return DatasetConfig.from_dict(d, source=str(path), base_dir=path.resolve().parent)
