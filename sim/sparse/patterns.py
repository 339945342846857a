"""Sparse-point patterns for sparsity studies, independent of tracking.

Every sampler picks exactly ``n`` distinct pixels among the eligible ones (valid depth, and for ``edges``
enough image gradient), drawing its randomness from the ``np.random.Generator`` it is given. When fewer
than ``n`` pixels are eligible it returns all of them and the result reports the shortfall; it never pads.

* ``uniform`` — uniformly at random.
* ``grid`` — a regular lattice (square cells, one random sub-cell offset) as fine as needed for ``n``
  valid nodes; surplus nodes are thinned evenly in row-major order.
* ``clustered`` — around ``clusters`` random centres: pixels drawn without replacement with probability
  proportional to a sum of Gaussians (``sigma_px``), so clusters spill over only when they run out.
* ``lidar`` — ``lines`` horizontal scan lines (a random phase in the line spacing), points spread evenly
  along each line's valid pixels, the count per line proportional to its valid pixels.
* ``edges`` — pixels with grey-level gradient (Scharr, grey levels per pixel) of at least
  ``min_gradient``, drawn without replacement with probability proportional to the gradient.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.sim.sparse.params import params_from, require_float, require_int


@dataclass(frozen=True)
class SampledPixels:
    rows: np.ndarray  # (m,) int64
    cols: np.ndarray  # (m,) int64
    requested: int

    @property
    def shortfall(self) -> int:
        return self.requested - len(self.rows)

    def __len__(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class UniformParams:
    pass


@dataclass(frozen=True)
class GridParams:
    random_offset: bool = True  # False: nodes at the cell centres

    def __post_init__(self) -> None:
        if not isinstance(self.random_offset, bool):
            raise InputError(f"grid random_offset must be true or false, got {self.random_offset!r}")


@dataclass(frozen=True)
class ClusteredParams:
    clusters: int = 8
    sigma_px: float = 12.0

    def __post_init__(self) -> None:
        require_int("clustered clusters", self.clusters, 1)
        require_float("clustered sigma_px", self.sigma_px, 0.0, strict=True)


@dataclass(frozen=True)
class LidarParams:
    lines: int = 16
    random_phase: bool = True  # False: lines at the centres of equal bands

    def __post_init__(self) -> None:
        require_int("lidar lines", self.lines, 1)


@dataclass(frozen=True)
class EdgesParams:
    min_gradient: float = 8.0  # grey levels per pixel

    def __post_init__(self) -> None:
        require_float("edges min_gradient", self.min_gradient, 0.0, strict=True)


def _weighted_without_replacement(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``min(n, #positive)`` distinct entries drawn one by one with probability proportional to
    ``weights`` (successive sampling, via the Gumbel top-k trick); zero weights are never drawn."""
    positive = np.flatnonzero(weights > 0)
    if len(positive) <= n:
        return positive
    keys = np.log(weights[positive]) + rng.gumbel(size=len(positive))
    return positive[np.argpartition(-keys, n - 1)[:n]]


def _uniform(
    valid: np.ndarray, n: int, rng: np.random.Generator, rgb: np.ndarray | None, params: UniformParams
) -> np.ndarray:
    idx = np.flatnonzero(valid)
    return rng.choice(idx, size=min(n, len(idx)), replace=False) if len(idx) > n else idx


def _grid_nodes(shape: tuple[int, int], step: float, offset: np.ndarray) -> np.ndarray:
    h, w = shape
    xs = np.unique(np.floor((offset[0] + np.arange(int(np.ceil(w / step)) + 1)) * step).astype(np.int64))
    ys = np.unique(np.floor((offset[1] + np.arange(int(np.ceil(h / step)) + 1)) * step).astype(np.int64))
    xs, ys = xs[xs < w], ys[ys < h]
    return (ys[:, None] * w + xs[None, :]).reshape(-1)


def _grid(
    valid: np.ndarray, n: int, rng: np.random.Generator, rgb: np.ndarray | None, params: GridParams
) -> np.ndarray:
    flat_valid = valid.reshape(-1)
    if np.count_nonzero(flat_valid) <= n:
        return np.flatnonzero(flat_valid)
    offset = rng.random(2) if params.random_offset else np.array([0.5, 0.5])

    def valid_nodes(step: float) -> np.ndarray:
        nodes = _grid_nodes(valid.shape, step, offset)
        return nodes[flat_valid[nodes]]

    # The coarsest lattice with at least n valid nodes (step 1 reaches every pixel, so it always has).
    lo, hi = 1.0, float(max(valid.shape))
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if len(valid_nodes(mid)) >= n:
            lo = mid
        else:
            hi = mid
    nodes = valid_nodes(lo)
    return nodes[np.rint(np.linspace(0, len(nodes) - 1, n)).astype(np.int64)]


def _clustered(
    valid: np.ndarray, n: int, rng: np.random.Generator, rgb: np.ndarray | None, params: ClusteredParams
) -> np.ndarray:
    idx = np.flatnonzero(valid)
    if len(idx) <= n:
        return idx
    centres = rng.choice(idx, size=min(params.clusters, len(idx)), replace=False)
    impulses = np.zeros(valid.shape, np.float64)
    impulses.reshape(-1)[centres] = 1.0
    density = cv2.GaussianBlur(impulses, (0, 0), params.sigma_px, borderType=cv2.BORDER_CONSTANT).reshape(-1)
    # A tiny floor keeps every valid pixel eligible, so n points always exist; it only matters once the
    # clusters themselves are used up.
    weights = np.where(valid.reshape(-1), density + 1e-12 * density.max(), 0.0)
    return _weighted_without_replacement(weights, n, rng)


def _lidar(
    valid: np.ndarray, n: int, rng: np.random.Generator, rgb: np.ndarray | None, params: LidarParams
) -> np.ndarray:
    h, w = valid.shape
    lines = min(params.lines, h)
    phase = rng.random() if params.random_phase else 0.5
    rows = np.unique(np.floor((phase + np.arange(lines)) * h / lines).astype(np.int64))
    cols_per_row = [np.flatnonzero(valid[r]) for r in rows]
    counts = np.array([len(c) for c in cols_per_row])
    if counts.sum() <= n:
        return np.concatenate([r * w + c for r, c in zip(rows, cols_per_row)]).astype(np.int64)
    # Largest-remainder allocation of n over the lines; each share stays below its line's count.
    share = n * counts / counts.sum()
    take = np.floor(share).astype(np.int64)
    take[np.argsort(-(share - take), kind="stable")[: n - take.sum()]] += 1
    picks = [
        r * w + c[np.rint(np.linspace(0, len(c) - 1, k)).astype(np.int64)]
        for r, c, k in zip(rows, cols_per_row, take)
        if k > 0
    ]
    return np.concatenate(picks)


def image_gradient(rgb: np.ndarray) -> np.ndarray:
    """Grey-level gradient magnitude (Scharr, in grey levels per pixel), H x W float32."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb
    gray = gray.astype(np.float32)
    gx = cv2.Scharr(gray, cv2.CV_32F, 1, 0) / 32.0  # the Scharr kernel weighs a unit slope 32
    gy = cv2.Scharr(gray, cv2.CV_32F, 0, 1) / 32.0
    return np.hypot(gx, gy)


def _edges(
    valid: np.ndarray, n: int, rng: np.random.Generator, rgb: np.ndarray | None, params: EdgesParams
) -> np.ndarray:
    if rgb is None:
        raise InputError("the 'edges' pattern needs the RGB frame")
    magnitude = image_gradient(rgb).reshape(-1).astype(np.float64)
    weights = np.where(valid.reshape(-1) & (magnitude >= params.min_gradient), magnitude, 0.0)
    return _weighted_without_replacement(weights, n, rng)


@dataclass(frozen=True)
class Sampler:
    """One pattern: its settings dataclass and ``draw(valid, n, rng, rgb, params)`` -> flat pixel indices."""

    params: type
    draw: Callable[[np.ndarray, int, np.random.Generator, "np.ndarray | None", Any], np.ndarray]


SAMPLERS: Registry[Sampler] = Registry(
    "sparse pattern",
    {
        "uniform": Sampler(UniformParams, _uniform),
        "grid": Sampler(GridParams, _grid),
        "clustered": Sampler(ClusteredParams, _clustered),
        "lidar": Sampler(LidarParams, _lidar),
        "edges": Sampler(EdgesParams, _edges),
    },
)


def sample_pattern(
    name: str, n: int, valid: np.ndarray, rng: np.random.Generator, rgb: np.ndarray | None = None, params: Any = None
) -> SampledPixels:
    """Exactly ``n`` distinct eligible pixels of pattern ``name`` (fewer only when fewer are eligible).

    ``valid``: H x W bool, where depth is known; ``rgb``: the frame (needed by ``edges``).
    """
    sampler = SAMPLERS.get(name)
    require_int("sparse points", n, 1)
    valid = np.asarray(valid, dtype=bool)
    if valid.ndim != 2:
        raise InputError(f"a validity mask is H x W, got shape {valid.shape}")
    if rgb is not None and np.asarray(rgb).shape[:2] != valid.shape:
        raise InputError(f"RGB frame {np.asarray(rgb).shape[:2]} and depth {valid.shape} differ in size")
    flat = np.sort(sampler.draw(valid, int(n), rng, rgb, params_from(sampler.params, params, f"{name} pattern")))
    rows, cols = np.divmod(flat.astype(np.int64), valid.shape[1])
    return SampledPixels(rows, cols, int(n))
