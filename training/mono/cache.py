"""train-mono's frame cache: RGB, ground-truth inverse depth and validity of every frame of a source in one HDF5
file, named by a hash of the settings that made it (reused while they are unchanged)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.training.inputs import resize_linear, resize_nearest
from visynth.training.mono.config import MonoSource

CACHE_FORMAT = "visynth-mono-cache"
CACHE_VERSION = 1


def target_inverse(
    depth_m: np.ndarray, valid_range: tuple[float, float], no_surface: str
) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth metres -> (inverse depth, validity): valid inside the range; depth 0 with no_surface 'zero'
    is valid with inverse depth 0."""
    depth = np.asarray(depth_m, np.float32)
    valid = (depth > valid_range[0]) & (depth < valid_range[1])
    inverse = np.zeros(depth.shape, np.float32)
    inverse[valid] = 1.0 / depth[valid]
    if no_surface == "zero":
        valid |= depth == 0
    return inverse, valid


def mono_cache_path(
    cache_dir: str | os.PathLike,
    source: MonoSource,
    size: tuple[int, int] | None,
    valid_range: tuple[float, float],
    seed: int,
) -> Path:
    spec = {
        "format": CACHE_FORMAT,
        "version": CACHE_VERSION,
        "source": dataclasses.asdict(source.resolved()),
        "no_surface": source.no_surface,
        "size": list(size) if size else None,
        "valid_range": list(valid_range),
        "seed": seed,
    }
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return Path(cache_dir).expanduser().resolve() / f"mono-cache-{digest}.h5"


def build_mono_cache(source: MonoSource, cache_dir, size, valid_range, seed: int = 0, progress: bool = True) -> Path:
    """RGB + ground-truth inverse depth + validity of every frame of ``source`` in one HDF5 file (reused while
    the settings are unchanged). A source whose frames hold no valid ground truth at all is refused."""
    import h5py
    from tqdm import tqdm

    path = mono_cache_path(cache_dir, source, size, valid_range, seed)
    if path.is_file():
        return path
    n, frames = source.frames()
    if n == 0:
        raise InputError(f"{source.root}: the {source.kind} source has no frames")
    path.parent.mkdir(parents=True, exist_ok=True)
    empty = 0
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"], f.attrs["version"] = CACHE_FORMAT, CACHE_VERSION
        f.attrs["source"] = json.dumps(dataclasses.asdict(source), default=str)
        bar = tqdm(total=n, desc=f"cache {source.kind}:{Path(source.root).name}", unit="frame", disable=not progress)
        for k, frame in enumerate(frames):
            sample = frame.sample
            shape = size or (sample.height, sample.width)
            if k == 0:
                f.create_dataset("rgb", (n, *shape, 3), np.uint8, chunks=(1, *shape, 3), compression="lzf")
                f.create_dataset("inv", (n, *shape), np.float32, chunks=(1, *shape), compression="lzf")
                f.create_dataset("valid", (n, *shape), bool, chunks=(1, *shape), compression="lzf")
                f.create_dataset("names", (n,), h5py.string_dtype())
            elif shape != f["inv"].shape[1:]:
                raise InputError(
                    f"{sample.name}: frame is {sample.width}x{sample.height} but earlier frames of "
                    f"{source.root} are {f['inv'].shape[2]}x{f['inv'].shape[1]}; set data.cache_size"
                )
            inverse, valid = target_inverse(sample.depth_gt_m, valid_range, source.no_surface)
            valid = resize_nearest(valid, shape)
            f["inv"][k] = np.where(valid, resize_nearest(inverse, shape), 0)
            f["valid"][k] = valid
            f["rgb"][k] = resize_linear(sample.rgb, shape)
            f["names"][k] = sample.name
            empty += int(not valid.any())
            bar.update()
        bar.close()
        if empty == n:
            raise InputError(
                f"{source.root}: none of the {n} {source.kind} frames has ground-truth depth inside "
                f"{list(valid_range)} m; monocular training needs ground truth"
            )
        f.attrs["empty_frames"] = empty
        f.attrs["complete"] = True
    return path
