"""``visynth dataset build``: a dataset config -> many sequences under DIR/<split>/<scene_id>/<sequence_id>/.

``plan`` is a pure function of the config: scene ids, seeds, splits and each sequence's exact
``GenerateConfig``. ``build`` runs the plan on an executor and keeps ``manifest.json`` current after every
sequence, so an interrupted build resumes: finished sequences are skipped, unfinished ones resume frame by
frame inside ``generate``. A sequence that fails is retried (``attempts`` per run), then recorded as failed
with its error while the others go on.

Seeds: scene k of family entry ``name`` gets ``stream(seed, "dataset", "scene", name, k)``; its sequences
(one per trajectory type and renderer) are recorded with that seed, since ``GenerateConfig.seed`` also seeds
the scene. Splits are dealt per family entry in scene order (``split_sequence``), so a scene (with all its
sequences) is in exactly one split, every family is spread over the splits in the configured fractions, and a family
grown at the same fractions keeps every earlier scene's split: a larger study holds out what the smaller one did.
"""

from __future__ import annotations

import fcntl
import sys
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from tqdm import tqdm

from visynth.base.errors import InputError
from visynth.base.io import claim_output, remove_temp_files
from visynth.base.seeding import stream
from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.params import load_imu_params
from visynth.sim.dataset.camera import apply
from visynth.sim.dataset.config import DatasetConfig, FamilySpec
from visynth.sim.dataset.executors import check_executor, make_executor
from visynth.sim.dataset.manifest import MANIFEST, Manifest, SequenceRecord, load_manifest, manifest_path
from visynth.sim.generate import GenerateConfig
from visynth.sim.sequence.meta import config_hash, read_meta

LOCK = ".build.lock"


def scene_ids(fam: FamilySpec) -> list[str]:
    return [f"{fam.name}_{k:04d}" for k in range(fam.scenes)]


def scene_seed(root_seed: int, fam: FamilySpec, k: int) -> int:
    return int(stream(root_seed, "dataset", "scene", fam.name, str(k)).integers(0, 2**31 - 1))


def split_sequence(n: int, splits: tuple[tuple[str, float], ...]) -> list[str]:
    """The split of each of n scenes, in index order. Scene k joins the split furthest behind its share of k + 1
    scenes (ties to the earlier split), so every prefix's counts are within one of its fractions (exact where they
    are whole numbers) and a scene's split depends on its index alone: n + m scenes begin with n scenes' splits.
    Scene contents are independent seeded draws, so which indices are held out carries no bias."""
    shares = [Fraction(frac).limit_denominator(10**6) for _, frac in splits]  # exact ties: 0.1 * 5 is 1/2
    counts = [0] * len(splits)
    out = []
    for k in range(n):
        j = max(range(len(splits)), key=lambda i: (shares[i] * (k + 1) - counts[i], -i))
        counts[j] += 1
        out.append(splits[j][0])
    return out


def assign_splits(config: DatasetConfig) -> dict[str, list[str]]:
    """split -> sorted scene ids; each family entry dealt in scene order by ``split_sequence``."""
    out: dict[str, list[str]] = {name: [] for name in config.split_names}
    for fam in config.families:
        ids = scene_ids(fam)
        for sid, split in zip(ids, split_sequence(len(ids), config.splits)):
            out[split].append(sid)
    return {k: sorted(v) for k, v in out.items()}


def _generate_dict(
    config: DatasetConfig,
    fam: FamilySpec,
    seed: int,
    trajectory: str,
    renderer: str,
    imu: str | None,
    where: str,
    scene_id: str = "",
    sequence_id: str = "",
) -> dict:
    d = {
        **dict(config.generate),
        **dict(fam.generate),
        "preset": fam.family,
        "trajectory": trajectory,
        "renderer": renderer,
        "seed": seed,
        "frames": config.frames,
        "fps": config.fps,
        "width": config.width,
        "height": config.height,
        "quality": config.quality,
        "imu": imu,
        "meshes": fam.meshes,
        "sparse": fam.sparse,
    }
    camera = fam.camera if fam.camera is not None else config.camera
    if camera is not None:  # intrinsics and realism drawn for this sequence
        d = apply(camera.draw(config.seed, scene_id, sequence_id), d)
    try:
        return GenerateConfig.from_dict(d, source=where).to_dict()
    except (InputError, ImuInputError) as e:
        raise InputError(f"{where}: {e}") from None


def _check_inputs(fam: FamilySpec) -> None:
    """Files the family names must exist before anything runs (a corrupt one fails at its sequences)."""
    for m in fam.meshes:
        if not Path(m).is_file():
            raise InputError(f"families[{fam.name}]: mesh {m} not found")
    for name in fam.imu:
        try:
            load_imu_params(name)
        except ImuInputError as e:
            raise InputError(f"families[{fam.name}]: imu: {e}") from None


def plan(config: DatasetConfig) -> Manifest:
    """Every sequence of the dataset, pending, in a fixed order (split, scene, sequence)."""
    splits = assign_splits(config)
    split_of = {sid: split for split, ids in splits.items() for sid in ids}
    records = []
    for fam in config.families:
        _check_inputs(fam)
        for k, sid in enumerate(scene_ids(fam)):
            seed = scene_seed(config.seed, fam, k)
            for seq_id, trajectory, renderer in fam.sequence_names():
                imu = None
                if fam.imu:
                    imu = fam.imu[int(stream(config.seed, "dataset", "imu", sid, seq_id).integers(len(fam.imu)))]
                where = f"families[{fam.name}] scene {sid} sequence {seq_id}"
                gen = _generate_dict(config, fam, seed, trajectory, renderer, imu, where, sid, seq_id)
                records.append(SequenceRecord(split_of[sid], sid, seq_id, fam.family, seed, config.frames, gen))
    records.sort(key=lambda r: (config.split_names.index(r.split), r.scene, r.sequence))
    return Manifest(config.to_dict(), config_hash(config.content_dict()), splits, records)


@contextmanager
def build_lock(out: Path):
    out.mkdir(parents=True, exist_ok=True)
    made = not (out / LOCK).exists()
    with open(out / LOCK, "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{out}: another `visynth dataset build` is writing this folder") from None
        try:
            yield
        except InputError:  # a refused build leaves no lock file it made (it holds the lock: nobody else uses it)
            if made:
                (out / LOCK).unlink(missing_ok=True)
            raise


def _still_complete(out: Path, r: SequenceRecord) -> bool:
    try:
        meta = read_meta(r.path(out))
    except InputError:
        return False
    return meta is not None and meta.get("status") == "complete" and r.checksum_path(out).is_file()


def _resume_manifest(out: Path, planned: Manifest) -> Manifest:
    """The planned manifest carrying over what an earlier run of the same config recorded."""
    if not manifest_path(out).is_file():
        if any(not p.name.startswith(".") for p in out.iterdir()):
            raise InputError(f"{out}: the folder is not empty and holds no {MANIFEST}; choose an empty or new --out")
        return planned
    old = load_manifest(out)
    if old.config_hash != planned.config_hash:
        raise InputError(
            f"{out}: holds a dataset of another config (config hash {old.config_hash} != "
            f"{planned.config_hash}); use another --out"
        )
    previous = {r.id: r for r in old.sequences}
    for r in planned.sequences:
        p = previous.get(r.id)
        if p is None:
            continue
        r.attempts, r.error = p.attempts, p.error
        if p.status == "complete" and _still_complete(out, p):
            r.status, r.files, r.bytes, r.sha256 = "complete", p.files, p.bytes, p.sha256
        elif p.status == "failed":
            r.status = "failed"
    return planned


@dataclass(frozen=True)
class BuildSummary:
    out: Path
    total: int
    complete: int
    failed: int
    skipped: int  # complete before this run
    ran: int  # sequences that finished in this run
    frames_rendered: int
    seconds: float
    failures: tuple[tuple[str, str], ...]  # (sequence id, error)


def _record(r: SequenceRecord, outcome, tries: int, attempts: int) -> bool:
    """Put one attempt's outcome into the record; True when the sequence should be tried again."""
    r.attempts += 1
    if outcome.ok:
        r.status, r.error = "complete", None
        r.files, r.bytes, r.sha256 = outcome.files, outcome.bytes, outcome.sha256
        return False
    r.error = outcome.error
    r.status = "pending" if tries < attempts else "failed"
    return r.status == "pending"


def build(
    config: DatasetConfig,
    out: str | Path,
    workers: int | None = None,
    executor: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
) -> BuildSummary:
    out = Path(out).absolute()  # workers may run in another folder
    planned = plan(config)  # validates everything before any file is written
    check_executor(executor, workers, ray_address)
    claim_output(out, "--out", is_ours=lambda folder: manifest_path(folder).is_file())
    with build_lock(out):
        remove_temp_files(out)  # an interrupted run's (this lock's holder owns the whole folder)
        manifest = _resume_manifest(out, planned)
        todo = [r for r in manifest.sequences if r.status != "complete"]
        skipped = len(manifest.sequences) - len(todo)
        ex = make_executor(executor, workers, ray_address) if todo else None  # bad settings fail before any write
        t0 = time.perf_counter()
        ran = rendered = 0
        tries: dict[str, int] = {}  # attempts in this run
        queue, inflight = deque(todo), {}
        bar = tqdm(
            total=len(manifest.sequences), initial=skipped, unit="seq", desc=f"build {out.name}", disable=not progress
        )
        try:
            manifest.save(out)
            while queue or inflight:
                while queue and len(inflight) < ex.capacity:
                    r = queue.popleft()
                    inflight[ex.submit(out, r)] = r
                for handle, outcome in ex.wait(list(inflight)):
                    r = inflight.pop(handle)
                    tries[r.id] = tries.get(r.id, 0) + 1
                    if _record(r, outcome, tries[r.id], config.attempts):
                        bar.write(
                            f"{r.id}: attempt {tries[r.id]} of {config.attempts} failed, retrying: {r.error}",
                            file=sys.stderr,
                        )
                        queue.append(r)  # behind the others: a transient cause has time to pass
                    else:
                        if outcome.ok:
                            ran, rendered = ran + 1, rendered + outcome.rendered
                        else:
                            bar.write(f"{r.id}: failed after {tries[r.id]} attempts: {r.error}", file=sys.stderr)
                        bar.update(1)
                        bar.set_postfix(failed=manifest.counts()["failed"], refresh=False)
                    manifest.save(out)
        finally:
            bar.close()
            if ex is not None:
                ex.close()
    counts = manifest.counts()
    failures = tuple((r.id, r.error or "") for r in manifest.sequences if r.status == "failed")
    return BuildSummary(
        out,
        len(manifest.sequences),
        counts["complete"],
        counts["failed"],
        skipped,
        ran,
        rendered,
        time.perf_counter() - t0,
        failures,
    )
