"""train-mono's frame cache: RGB, ground-truth inverse depth and validity of every frame of a source in one HDF5
file, named by a hash of the settings that made it (reused while they are unchanged). The file itself is
training.cache's (name, atomic write, frame datasets), as the SML cache's is."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.training.align import DepthRange
from visynth.training.cache import cache_file, check_frame_size, create_frame_datasets, write_cache
from visynth.training.inputs import resize_linear, resize_nearest, target_inverse_depth
from visynth.training.mono.config import MonoSource

CACHE_FORMAT = "visynth-mono-cache"
CACHE_VERSION = 1


def target_inverse(
    depth_m: np.ndarray, valid_range: tuple[float, float], no_surface: str
) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth metres -> (inverse depth, validity): training.inputs.target_inverse_depth (valid inside the
    range); depth 0 with no_surface 'zero' is valid with inverse depth 0."""
    depth = np.asarray(depth_m, np.float32)
    inverse, valid = target_inverse_depth(depth, DepthRange(*valid_range))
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
    return cache_file(cache_dir, "mono-cache", spec)


def build_mono_cache(source: MonoSource, cache_dir, size, valid_range, seed: int = 0, progress: bool = True) -> Path:
    """RGB + ground-truth inverse depth + validity of every frame of ``source`` in one HDF5 file (reused while
    the settings are unchanged). A source whose frames hold no valid ground truth at all is refused."""
    from tqdm import tqdm

    path = mono_cache_path(cache_dir, source, size, valid_range, seed)
    if path.is_file():
        return path
    n, frames = source.frames()
    if n == 0:
        raise InputError(f"{source.root}: the {source.kind} source has no frames")
    empty = 0
    with write_cache(path, CACHE_FORMAT, CACHE_VERSION) as f:
        f.attrs["source"] = json.dumps(dataclasses.asdict(source), default=str)
        bar = tqdm(total=n, desc=f"cache {source.kind}:{Path(source.root).name}", unit="frame", disable=not progress)
        for k, frame in enumerate(frames):
            sample = frame.sample
            shape = size or (sample.height, sample.width)
            if k == 0:
                create_frame_datasets(f, n, shape, {"inv": np.float32, "valid": bool}, rgb=True)
            elif size is None:
                check_frame_size(sample.name, shape, f["inv"].shape[1:], f"frames of {source.root}")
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
    return path
