"""The dataset manifest (``DIR/manifest.json``) and the per-sequence checksum lists: the one module that
reads and writes both.

``manifest.json`` records the config and its hash, the scene-disjoint splits, and per sequence its place,
seed, frame count, the exact ``GenerateConfig`` it was made with, its status (``pending`` | ``complete`` |
``failed``, with the error text and the number of attempts) and the sha256 of its checksum list.
``DIR/checksums/<split>/<scene>/<sequence>.sha256`` lists every file of a sequence in ``sha256sum`` format,
paths relative to DIR (so ``cd DIR && sha256sum -c checksums/.../x.sha256`` checks it too).
Both are written atomically; the manifest holds nothing that depends on timing, host or executor, so the same
config gives the same manifest bytes.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from visynth.base.errors import InputError
from visynth.base.io import TEMP_MARK, atomic_write, require_folder

MANIFEST = "manifest.json"
FORMAT = "visynth-dataset"
FORMAT_VERSION = 1
STATUSES = ("pending", "complete", "failed")


@dataclass
class SequenceRecord:
    split: str
    scene: str
    sequence: str
    family: str
    seed: int
    frames: int
    generate: dict  # sim.generate.GenerateConfig.to_dict()
    status: str = "pending"
    attempts: int = 0  # over all runs
    error: str | None = None  # the last failure's message
    files: int | None = None
    bytes: int | None = None
    sha256: str | None = None  # sha256 of the checksum list's text

    @property
    def id(self) -> str:
        return f"{self.split}/{self.scene}/{self.sequence}"

    def path(self, root: Path) -> Path:
        return Path(root) / self.split / self.scene / self.sequence

    def checksum_path(self, root: Path) -> Path:
        return Path(root) / "checksums" / self.split / self.scene / f"{self.sequence}.sha256"


@dataclass
class Manifest:
    config: dict
    config_hash: str
    splits: dict[str, list[str]]  # split -> scene ids
    sequences: list[SequenceRecord] = field(default_factory=list)

    def save(self, root: Path) -> None:
        d = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "config_hash": self.config_hash,
            "config": self.config,
            "splits": self.splits,
            "sequences": [asdict(s) for s in self.sequences],
        }
        atomic_write(Path(root) / MANIFEST, json.dumps(d, indent=1, sort_keys=True) + "\n")

    def counts(self) -> dict[str, int]:
        return {s: sum(r.status == s for r in self.sequences) for s in STATUSES}


def manifest_path(root: Path) -> Path:
    return Path(root) / MANIFEST


def load_manifest(root: str | Path) -> Manifest:
    require_folder(root, "dataset folder")
    path = manifest_path(Path(root))
    if not path.is_file():
        raise InputError(f"{root}: no {MANIFEST}, so not a visynth dataset (build one with `visynth dataset build`)")
    try:
        d = json.loads(path.read_text())
        if d.get("format") != FORMAT:
            raise ValueError(f"format is {d.get('format')!r}, not {FORMAT!r}")
        if d.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"format_version {d.get('format_version')!r}; this visynth reads {FORMAT_VERSION}")
        records = [SequenceRecord(**s) for s in d["sequences"]]
        return Manifest(d["config"], d["config_hash"], d["splits"], records)
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise InputError(f"{path}: not a readable dataset manifest ({e})") from None


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sequence_files(root: Path, record: SequenceRecord) -> list[str]:
    """The sequence's files, relative to the dataset root, sorted (base.io's temporary names excluded)."""
    base = record.path(root)
    return sorted(
        p.relative_to(root).as_posix()
        for p in base.rglob("*")
        if p.is_file() and not any(TEMP_MARK in part for part in p.relative_to(base).parts)
    )


def checksum_lines(root: Path, files: list[str]) -> str:
    return "".join(f"{file_sha256(Path(root) / rel)}  {rel}\n" for rel in files)


def write_checksums(root: Path, record: SequenceRecord) -> tuple[int, int, str]:
    """Hash every file of a finished sequence into its checksum list; returns (files, bytes, list sha256)."""
    root = Path(root)
    files = sequence_files(root, record)
    text = checksum_lines(root, files)
    atomic_write(record.checksum_path(root), text)
    size = sum((root / rel).stat().st_size for rel in files)
    return len(files), size, hashlib.sha256(text.encode()).hexdigest()


def read_checksums(root: Path, record: SequenceRecord) -> tuple[dict[str, str], str] | None:
    """{relative path: sha256} and the list's own sha256, or None when the list is missing."""
    path = record.checksum_path(root)
    if not path.is_file():
        return None
    text = path.read_text()
    out = {}
    for line in text.splitlines():
        digest, _, rel = line.partition("  ")
        out[rel] = digest
    return out, hashlib.sha256(text.encode()).hexdigest()
