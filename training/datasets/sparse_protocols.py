"""Sparse-depth protocols for datasets that ship none (NYUv2): which pixels of the ground truth are "measured".

- ``UniformRandom(n)``: n pixels drawn uniformly, without replacement, among those with valid depth (the NLSPN
  protocol draws 500 this way).
- ``HarrisKMeans(n)``: KBNet's NYUv2 protocol (setup_dataset_nyu_v2.py): Harris response on the grey image
  (block 5, aperture 3, k 0.04), a set of candidate pixels (30000), k-means on their (row, col) into n centres,
  each centre snapped to the nearest still-unused pixel with valid depth, so the count is exact.
  ``candidate_order="strongest"`` takes the 30000 highest responses among valid pixels (actual corners);
  ``"kbnet"`` reproduces KBNet's script, which sorts (response x valid) ascending over all pixels and so picks
  the most negative responses (edges).

Counts are exact: a frame with fewer valid pixels than n gets all of them, and the shortfall is reported in the
result (``SparsePoints.shortfall``), never padded. All randomness comes from the Generator passed in
(``base.seeding.stream``), so a frame's points depend only on its seed.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
import scipy.cluster.vq
from scipy.spatial import cKDTree

from visynth.base.errors import InputError


@dataclass(frozen=True)
class SparsePoints:
    """The drawn points: pixel coordinates plus the H x W sparse depth / validity images they make."""

    protocol: str
    requested: int
    rows: np.ndarray
    cols: np.ndarray
    depth_m: np.ndarray
    valid: np.ndarray

    @property
    def count(self) -> int:
        return int(self.rows.size)

    @property
    def shortfall(self) -> int:
        """How many of the requested points could not be placed (fewer valid pixels than requested)."""
        return self.requested - self.count


class SparseProtocol(Protocol):
    name: str
    n_points: int

    def sample(self, rgb: np.ndarray, depth_m: np.ndarray, rng: np.random.Generator) -> SparsePoints: ...


def _check_inputs(rgb: np.ndarray | None, depth_m: np.ndarray) -> np.ndarray:
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise InputError(f"sparse protocols take an H x W depth map, got shape {depth_m.shape}")
    if rgb is not None and (rgb.shape[:2] != depth_m.shape or rgb.ndim != 3 or rgb.shape[2] != 3):
        raise InputError(f"rgb {rgb.shape} must be H x W x 3 with H x W = depth {depth_m.shape}")
    return np.isfinite(depth_m) & (depth_m > 0)


def _check_count(n_points: int) -> None:
    if not isinstance(n_points, (int, np.integer)) or isinstance(n_points, bool) or n_points < 1:
        raise InputError(f"a sparse protocol needs a positive integer number of points, got {n_points!r}")


def _points(protocol: str, requested: int, rows: np.ndarray, cols: np.ndarray, depth_m: np.ndarray) -> SparsePoints:
    order = np.lexsort((cols, rows))  # raster order: stable output whatever order the points were chosen in
    rows, cols = rows[order].astype(np.int64), cols[order].astype(np.int64)
    valid = np.zeros(depth_m.shape, dtype=bool)
    valid[rows, cols] = True
    sparse = np.where(valid, depth_m, 0.0).astype(np.float32)
    return SparsePoints(protocol, int(requested), rows, cols, sparse, valid)


@dataclass(frozen=True)
class UniformRandom:
    n_points: int = 500
    name: str = "uniform"

    def __post_init__(self) -> None:
        _check_count(self.n_points)

    def sample(self, rgb: np.ndarray | None, depth_m: np.ndarray, rng: np.random.Generator) -> SparsePoints:
        valid_depth = _check_inputs(rgb, depth_m)
        candidates = np.flatnonzero(valid_depth)
        if candidates.size > self.n_points:
            candidates = rng.choice(candidates, size=self.n_points, replace=False)
        rows, cols = np.unravel_index(candidates, depth_m.shape)
        return _points(self.name, self.n_points, rows, cols, np.asarray(depth_m))


def _snap_to_distinct(centres: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Index into ``pixels`` of the nearest not-yet-used pixel for each centre, in centre order."""
    tree = cKDTree(pixels)
    taken = np.zeros(len(pixels), dtype=bool)
    chosen = np.empty(len(centres), dtype=np.int64)
    k = min(8, len(pixels))
    _, neighbours = tree.query(centres, k=k)
    neighbours = np.asarray(neighbours).reshape(len(centres), k)
    for i, centre in enumerate(centres):
        row, width = neighbours[i], k
        while True:
            free = row[~taken[row]]
            if free.size:
                chosen[i] = free[0]
                taken[free[0]] = True
                break
            # All k nearest are used (dense clusters): widen the search; always ends since len(centres) <= len(pixels).
            width = min(2 * width, len(pixels))
            row = np.asarray(tree.query(centre, k=width)[1]).reshape(-1)
    return chosen


@dataclass(frozen=True)
class HarrisKMeans:
    n_points: int = 1500
    n_candidates: int = 30000
    block_size: int = 5
    aperture: int = 3
    harris_k: float = 0.04
    kmeans_iters: int = 10
    candidate_order: str = "strongest"
    name: str = "harris_kmeans"

    def __post_init__(self) -> None:
        _check_count(self.n_points)
        _check_count(self.n_candidates)
        _check_count(self.kmeans_iters)
        if self.candidate_order not in ("strongest", "kbnet"):
            raise InputError(f"candidate_order must be 'strongest' or 'kbnet', got {self.candidate_order!r}")

    def harris_response(self, rgb: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
        return cv2.cornerHarris(grey, blockSize=self.block_size, ksize=self.aperture, k=self.harris_k)

    def candidates(self, rgb: np.ndarray, valid_depth: np.ndarray) -> np.ndarray:
        """Flat pixel indices of the candidate corners."""
        response = self.harris_response(rgb).ravel()
        if self.candidate_order == "kbnet":
            masked = response * valid_depth.ravel()
            return np.argsort(masked, kind="stable")[: self.n_candidates]
        valid_flat = np.flatnonzero(valid_depth)
        count = min(max(self.n_candidates, self.n_points), valid_flat.size)
        strongest = np.argsort(-response[valid_flat], kind="stable")[:count]
        return valid_flat[strongest]

    def sample(self, rgb: np.ndarray, depth_m: np.ndarray, rng: np.random.Generator) -> SparsePoints:
        if rgb is None:
            raise InputError("the Harris-corner protocol needs the RGB image")
        valid_depth = _check_inputs(rgb, depth_m)
        depth_m = np.asarray(depth_m)
        valid_flat = np.flatnonzero(valid_depth)
        if valid_flat.size <= self.n_points:
            rows, cols = np.unravel_index(valid_flat, depth_m.shape)
            return _points(self.name, self.n_points, rows, cols, depth_m)
        candidate_flat = self.candidates(rgb, valid_depth)
        coords = np.stack(np.unravel_index(candidate_flat, depth_m.shape), axis=1).astype(np.float64)
        if len(coords) > self.n_points:
            with warnings.catch_warnings():
                # An empty cluster keeps its previous centre; snapping below still gives distinct pixels.
                warnings.simplefilter("ignore", UserWarning)
                centres, _ = scipy.cluster.vq.kmeans2(
                    coords, self.n_points, iter=self.kmeans_iters, minit="points", rng=rng
                )
        else:
            centres = coords
        valid_coords = np.stack(np.unravel_index(valid_flat, depth_m.shape), axis=1).astype(np.float64)
        chosen = valid_flat[_snap_to_distinct(centres, valid_coords)]
        rows, cols = np.unravel_index(chosen, depth_m.shape)
        return _points(self.name, self.n_points, rows, cols, depth_m)


PROTOCOLS = {"uniform": UniformRandom, "harris_kmeans": HarrisKMeans}


def parse_sparse_protocol(spec: str) -> SparseProtocol:
    """'uniform:500' or 'harris_kmeans:1500' (the count defaults to the literature's 500 / 1500)."""
    name, _, count = str(spec).partition(":")
    if name not in PROTOCOLS:
        raise InputError(f"unknown sparse protocol {spec!r}; choices: {', '.join(f'{n}[:N]' for n in PROTOCOLS)}")
    if not count:
        return PROTOCOLS[name]()
    try:
        n_points = int(count)
    except ValueError:
        raise InputError(f"sparse protocol {spec!r}: the count after ':' must be an integer") from None
    return PROTOCOLS[name](n_points=n_points)
