"""train-mono's dataset: frames of one or more mono caches as network inputs and targets (random scale-crops,
flips and the photometric augmentation, or a centre crop), and the trivial baseline image made from them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.training.cache import CacheReader, is_complete
from visynth.training.inputs import cover_size, resize_linear, resize_nearest
from visynth.training.mono.augment import augment_rgb
from visynth.training.mono.cache import CACHE_FORMAT
from visynth.training.mono.config import AugmentConfig
from visynth.training.mono.network import network_input


class MonoFrames(CacheReader, torch.utils.data.Dataset):
    """Frames of one or more mono caches -> dicts of x (3 x h x w), target_inv, target_valid (1 x h x w).

    augment: a random scale-crop, flip and the photometric augmentation, drawn from stream(seed, epoch, index);
    otherwise a centre crop of the covering size.
    """

    def __init__(
        self,
        paths: list[Path],
        size: tuple[int, int],
        augment: AugmentConfig | None = None,
        seed: int = 0,
        in_memory: bool = False,
    ) -> None:
        import h5py

        self.paths = [Path(p) for p in paths]
        self.size = tuple(size)
        self.augment = augment if augment is not None and augment.enabled else None
        self.seed = seed
        self.in_memory = in_memory
        self._arrays: dict = {}  # with in_memory: cache index -> (rgb, inv, valid), decoded once per process
        self.epoch = 0
        self.lengths = []
        for path in self.paths:
            with h5py.File(path, "r") as f:
                if not is_complete(f, CACHE_FORMAT):
                    raise InputError(f"{path}: not a complete visynth mono cache")
                self.lengths.append(int(f["inv"].shape[0]))
        self.offsets = np.cumsum([0] + self.lengths)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getstate__(self):
        state = super().__getstate__()
        state["_arrays"] = {}
        return state

    def _file(self, k: int):
        return self.handle(self.paths[k])

    def source_of(self, index: int) -> tuple[int, int]:
        k = int(np.searchsorted(self.offsets, index, side="right") - 1)
        return k, int(index - self.offsets[k])

    def raw(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k, i = self.source_of(index)
        if not self.in_memory:
            f = self._file(k)
            return f["rgb"][i], f["inv"][i], f["valid"][i]
        if k not in self._arrays:
            f = self._file(k)
            self._arrays[k] = (f["rgb"][:], f["inv"][:], f["valid"][:])
        rgb, inv, valid = self._arrays[k]
        return rgb[i], inv[i], valid[i]

    def __getitem__(self, index: int) -> dict:
        rgb, inv, valid = self.raw(index)
        full = cover_size(inv.shape, self.size)
        height, width = self.size
        if self.augment is not None:
            rng = stream(self.seed, "mono-augment", str(self.epoch), str(index))
            factor = rng.uniform(*self.augment.scale)
            full = (max(height, int(round(full[0] * factor))), max(width, int(round(full[1] * factor))))
            top, left = int(rng.integers(0, full[0] - height + 1)), int(rng.integers(0, full[1] - width + 1))
            flip = self.augment.flip and bool(rng.random() < 0.5)
        else:
            rng, top, left, flip = None, (full[0] - height) // 2, (full[1] - width) // 2, False
        rgb = resize_linear(rgb, full)
        valid = resize_nearest(valid, full)
        inv = np.where(valid, resize_nearest(inv, full), 0)

        def cut(a):
            a = a[top : top + height, left : left + width]
            return np.ascontiguousarray(a[:, ::-1] if flip else a)

        rgb, inv, valid = cut(rgb), cut(inv), cut(valid)
        if rng is not None:
            rgb = augment_rgb(rgb, self.augment, rng)
        return {
            "x": network_input(rgb),
            "target_inv": torch.from_numpy(inv.astype(np.float32))[None],
            "target_valid": torch.from_numpy(valid.astype(bool))[None],
            "index": index,
        }


def mean_inverse_depth_image(frames: MonoFrames, progress: bool = False) -> np.ndarray:
    """The trivial baseline: per-pixel mean of median-normalised target inverse depth over centre crops."""
    from tqdm import tqdm

    total = np.zeros(frames.size, np.float64)
    count = np.zeros(frames.size, np.float64)
    plain = MonoFrames(frames.paths, frames.size, augment=None, in_memory=frames.in_memory)
    for index in tqdm(range(len(plain)), desc="mean inverse depth", disable=not progress):
        item = plain[index]
        inv, valid = item["target_inv"][0].numpy(), item["target_valid"][0].numpy()
        positive = valid & (inv > 0)
        if not positive.any():
            continue
        total += np.where(valid, inv / np.median(inv[positive]), 0)
        count += valid
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    fill = float(np.mean(mean[count > 0])) if np.any(count > 0) else 1.0
    return np.where(count > 0, mean, fill).astype(np.float32)
