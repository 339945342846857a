"""Scale-map scaffolding: the second SML input channel (the paper, §III-B; docs/design.md §5).

At each valid sparse pixel i the knot value is ``v_i / z~_i`` (sparse metric inverse depth over globally
aligned inverse depth). Inside the convex hull of the knots the map is the linear interpolation over their
Delaunay triangulation; outside it is 1 (identity scale).

The reference (VI-Depth) is ``scipy.interpolate.griddata(points, values, grid, 'linear', fill_value=1.0)``
at full resolution, with points ``(column, row)`` in ``np.nonzero`` order. Most of its time goes to locating
every pixel in the triangulation. The fast path triangulates the knots itself and scan-converts each
triangle: knots sit on integer pixels, so which pixels a triangle covers (its boundary pixels included) is
decided in exact integer arithmetic, and each covered pixel gets the triangle's plane value. The hull is
closed: a pixel exactly on its boundary is inside. (griddata decides those pixels by rounding in its
point-location walk and now and then returns the fill value there, even at a knot; that is the only place
the two differ.)

Which triangulation: by default (``match_griddata_ties=False``) our own, ``training.delaunay`` (exact integer
predicates, several times faster than Qhull): a valid Delaunay triangulation, deterministic, and no Qhull call
(Qhull only for hand-made knots with repeated positions, or images wider than the exact predicates allow). When
the Delaunay triangulation is unique it is the one griddata's Qhull call builds too, so the two agree at every
pixel. When it is not (four or more knots on one empty circle, which integer pixel grids produce often: nearly
every frame at 1500 points), griddata's split of those knots is an artefact of Qhull's insertion order; ours
is another valid split, so the maps differ only inside those cocircular groups (``cocircular_region``).
``match_griddata_ties=True`` reproduces griddata bit for bit: such a frame is triangulated by the very Qhull
call griddata makes (``scipy.spatial.Delaunay`` of the same points, same options).

Paths: ``scaffold`` / ``scaffold_result`` (numpy in, numpy out; the scan conversion is a numba kernel) and
``scaffold_torch`` (a batch of tensors on any device: triangulation and row spans on the CPU, the per-pixel
fill on the tensors' device). Degenerate frames (fewer than 3 knots, or all knots on one line) give an
all-ones map and a flag, never an error.

Beyond the hull (``reach_beyond_hull``, visynth's option; the SML's ``scaffold_reach``): the paper's map is 1
outside the hull, so clustered points (XIVO's) leave most of the image without an anchor. With a reach r > 0
each outside pixel takes its nearest knot's value relaxed towards 1 over r image widths:
``1 + (v_nearest - 1) exp(-d / (r W))``. Inside the hull the map is unchanged.

Robust knots (``robust_knots``, visynth's option; the SML's ``scaffold_neighbours``): before interpolation each
knot takes the median (in log scale) of the values of its N nearest knots, itself included. A VIO landmark a few
per cent off, or a point on an edge whose GA depth is the background's, otherwise sets the scale of every
triangle that touches it. N = 1 is the paper's. ``ScaffoldOptions`` carries both settings.
"""

from __future__ import annotations

import enum
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import cv2
import numba
import numpy as np
import torch
from scipy.interpolate import griddata
from scipy.ndimage import distance_transform_edt
from scipy.spatial import Delaunay, QhullError, cKDTree

from visynth.base.checks import positive_int, positive_number
from visynth.base.errors import InputError
from visynth.training.delaunay import MAX_SIDE, _incircle, delaunay

MIN_KNOTS = 3


class ScaffoldStatus(enum.IntEnum):
    OK = 0
    TOO_FEW_POINTS = 1  # fewer than MIN_KNOTS knots
    COLLINEAR = 2  # every knot on one line: the hull has no area


@dataclass(frozen=True)
class Knots:
    """Scale anchors: integer pixel positions ``xy`` (n x 2, column then row) and their values."""

    xy: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        if self.xy.ndim != 2 or self.xy.shape[1] != 2 or self.xy.dtype != np.int64:
            raise InputError(f"scaffold knots: xy must be an n x 2 int64 array, got {self.xy.dtype} {self.xy.shape}")
        if self.values.shape != (self.xy.shape[0],):
            raise InputError(
                f"scaffold knots: expected one value per knot ({self.xy.shape[0]}), got shape {self.values.shape}"
            )
        bad = int(np.count_nonzero(~np.isfinite(self.values)))
        if bad:
            raise InputError(f"scaffold knots: {bad} knot values are NaN/inf; expected finite scales")

    def __len__(self) -> int:
        return int(self.xy.shape[0])


@dataclass(frozen=True)
class ScaffoldResult:
    scale_map: np.ndarray  # H x W float32, 1.0 outside the hull
    n_knots: int
    status: ScaffoldStatus

    @property
    def fallback(self) -> bool:
        return self.status != ScaffoldStatus.OK


@dataclass(frozen=True)
class ScaffoldBatch:
    """``scaffold_torch`` output: maps as a float32 tensor, per-frame knot counts and statuses as numpy."""

    scale_maps: Any
    n_knots: np.ndarray
    status: np.ndarray

    def __post_init__(self) -> None:
        if self.n_knots.shape != self.status.shape:
            raise ValueError(f"ScaffoldBatch: n_knots {self.n_knots.shape} and status {self.status.shape} differ")

    @property
    def fallback(self) -> np.ndarray:
        return self.status != ScaffoldStatus.OK


# ---------------------------------------------------------------------------------------------- knots


def _check_maps(ga_inv: np.ndarray, sparse_inv: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Validate the three H x W maps; returns valid as bool."""
    if ga_inv.ndim != 2:
        raise InputError(f"scaffold: expected H x W maps, got ga_inv of shape {ga_inv.shape}")
    if not (ga_inv.shape == sparse_inv.shape == valid.shape):
        raise InputError(
            "scaffold: ga_inv, sparse_inv and valid must have the same shape, got "
            f"{ga_inv.shape}, {sparse_inv.shape}, {valid.shape}"
        )
    if valid.dtype != bool:
        if not np.issubdtype(valid.dtype, np.number) or not np.all((valid == 0) | (valid == 1)):
            raise InputError(f"scaffold: valid must be boolean or hold only 0 and 1, got dtype {valid.dtype}")
        valid = valid != 0
    return valid


def _knot_values(ga_at: np.ndarray, sparse_at: np.ndarray) -> np.ndarray:
    bad = int(np.count_nonzero(~np.isfinite(sparse_at)))
    if bad:
        raise InputError(f"scaffold: sparse_inv holds {bad} NaN/inf values at valid pixels; expected finite 1/m")
    bad = int(np.count_nonzero(~(np.isfinite(ga_at) & (ga_at > 0))))
    if bad:
        raise InputError(
            f"scaffold: ga_inv is NaN/inf or <= 0 at {bad} valid sparse pixels; expected the clamped GA inverse depth"
        )
    return sparse_at / ga_at


def knots_from_maps(ga_inv: np.ndarray, sparse_inv: np.ndarray, valid: np.ndarray) -> Knots:
    """Knots ``v_i / z~_i`` at the valid sparse pixels, in ``np.nonzero`` (row-major) order as VI-Depth."""
    ga_inv, sparse_inv, valid = np.asarray(ga_inv), np.asarray(sparse_inv), np.asarray(valid)
    valid = _check_maps(ga_inv, sparse_inv, valid)
    index = np.flatnonzero(valid)
    values = _knot_values(
        ga_inv.reshape(-1)[index].astype(np.float64), sparse_inv.reshape(-1)[index].astype(np.float64)
    )
    rows, cols = np.divmod(index, valid.shape[1])
    return Knots(xy=np.column_stack([cols, rows]).astype(np.int64, copy=False), values=values)


# ---------------------------------------------------------------------------------------------- triangulation


def _triangulate(xy: np.ndarray, match_griddata_ties: bool = False) -> tuple[np.ndarray, ScaffoldStatus]:
    """A Delaunay triangulation of the knots (simplices n_tri x 3), griddata's own when asked, or a degenerate
    status."""
    if xy.shape[0] < MIN_KNOTS:
        return np.empty((0, 3), np.int64), ScaffoldStatus.TOO_FEW_POINTS
    if xy.max() < MAX_SIDE:
        try:
            simplices, has_tie = delaunay(xy)
        except ValueError:
            pass  # repeated knots (possible in hand-made Knots, never from maps): griddata's Qhull decides
        else:
            if len(simplices) == 0:
                return simplices, ScaffoldStatus.COLLINEAR
            if not (has_tie and match_griddata_ties):
                return simplices, ScaffoldStatus.OK
    # Exact collinearity test on the integer positions (Qhull would raise on these).
    d = xy - xy[0]
    moved = np.flatnonzero(np.any(d != 0, axis=1))
    if moved.size == 0 or not np.any(d[:, 0] * d[moved[0], 1] - d[:, 1] * d[moved[0], 0]):
        return np.empty((0, 3), np.int64), ScaffoldStatus.COLLINEAR
    try:
        # Exactly what LinearNDInterpolator does with griddata's points: same input, same Qhull options.
        tri = Delaunay(np.ascontiguousarray(xy, dtype=np.float64))
    except QhullError:
        return np.empty((0, 3), np.int64), ScaffoldStatus.COLLINEAR
    return tri.simplices.astype(np.int64), ScaffoldStatus.OK


def cocircular_region(xy: np.ndarray, simplices: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """H x W mask of the pixels in triangles on either side of a cocircular (tied) edge of ``simplices``: the
    only place two Delaunay triangulations of ``xy`` (ours and griddata's Qhull) may split the knots differently."""
    opposite = {}
    for t in simplices.tolist():
        for k in range(3):
            opposite[(t[(k + 1) % 3], t[(k + 2) % 3])] = (t, t[k])
    region = np.zeros(shape, bool)
    for (a, b), (t, _) in opposite.items():
        if (b, a) not in opposite or _incircle(xy, *t, opposite[(b, a)][1]) != 0:
            continue
        for tri in (t, opposite[(b, a)][0]):
            corners = xy[tri]
            (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
            rows, cols = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
            p, q, r = corners
            inside = np.ones(rows.shape, bool)
            for u, v in ((p, q), (q, r), (r, p)):  # closed triangle, counter-clockwise
                inside &= (v[0] - u[0]) * (rows - u[1]) - (v[1] - u[1]) * (cols - u[0]) >= 0
            region[y0 : y1 + 1, x0 : x1 + 1] |= inside
    return region


# ---------------------------------------------------------------------------------------------- scan conversion
# Knots are integer pixels, so the pixels of row y inside a triangle are ceil(x_left(y)) .. floor(x_right(y)),
# where x_left/x_right are rationals of small integers, rounded exactly: boundary pixels included.
# Pixels on an edge shared by two triangles are written by both; both planes agree there up to rounding.


@numba.njit(cache=True, nogil=True)
def _sorted_by_row(xy, simplices, t):
    i0, i1, i2 = simplices[t, 0], simplices[t, 1], simplices[t, 2]
    if xy[i1, 1] < xy[i0, 1]:
        i0, i1 = i1, i0
    if xy[i2, 1] < xy[i1, 1]:
        i1, i2 = i2, i1
    if xy[i1, 1] < xy[i0, 1]:
        i0, i1 = i1, i0
    return i0, i1, i2


@numba.njit(cache=True, nogil=True)
def _triangle_plane(xy, simplices, values, t):
    """Triangle t with its vertices sorted by row, and its linear interpolant v0 + gx (x - x0) + gy (y - y0);
    ``flat`` when it has no area."""
    i0, i1, i2 = _sorted_by_row(xy, simplices, t)
    x0, y0 = xy[i0, 0], xy[i0, 1]
    x1, y1 = xy[i1, 0], xy[i1, 1]
    x2, y2 = xy[i2, 0], xy[i2, 1]
    area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    v0 = values[i0]
    if area2 == 0:
        return x0, y0, x1, y1, x2, y2, v0, 0.0, 0.0, True
    dv1 = values[i1] - v0
    dv2 = values[i2] - v0
    gx = (dv1 * (y2 - y0) - dv2 * (y1 - y0)) / area2
    gy = (dv2 * (x1 - x0) - dv1 * (x2 - x0)) / area2
    return x0, y0, x1, y1, x2, y2, v0, gx, gy, False


@numba.njit(cache=True, nogil=True, inline="always")
def _edge_steps(xa, ya, xb, yb):
    """Per-row step of an edge's crossing x(y) = xa + (y - ya) dx / dy, dy > 0, as a whole part and a
    remainder in [0, dy): exact integer stepping, no division per row."""
    dy = yb - ya
    whole = (xb - xa) // dy  # floor division, also for dx < 0
    return whole, (xb - xa) - whole * dy, dy


@numba.njit(cache=True, nogil=True)
def _triangle_spans(x0, y0, x1, y1, x2, y2, firsts, lasts):
    """First and last pixel column of each row y0..y2 inside the triangle (vertices sorted by row, y0 < y2)
    into ``firsts[y - y0]``, ``lasts[y - y0]`` (last < first: no pixel). Each edge crossing is kept exactly
    as q + r / dy, so its floor is q and its ceiling q + (r > 0): boundary pixels are decided exactly."""
    long_q, long_r = x0, 0
    long_whole, long_rest, long_dy = _edge_steps(x0, y0, x2, y2)
    if y1 > y0:  # rows y0 .. y1 - 1 cross edge 0-1 (all rows up to y2 when y1 == y2)
        short_q, short_r = x0, 0
        short_whole, short_rest, short_dy = _edge_steps(x0, y0, x1, y1)
    else:
        short_q, short_r = x1, 0
        short_whole, short_rest, short_dy = _edge_steps(x1, y1, x2, y2)
    for row in range(y2 - y0 + 1):
        if row == y1 - y0 and y0 < y1 < y2:  # switch to edge 1-2, which starts exactly at x1
            short_q, short_r = x1, 0
            short_whole, short_rest, short_dy = _edge_steps(x1, y1, x2, y2)
        lo_q, lo_r, hi_q = long_q, long_r, short_q
        if short_q < long_q or (short_q == long_q and short_r * long_dy < long_r * short_dy):
            lo_q, lo_r, hi_q = short_q, short_r, long_q
        firsts[row] = lo_q + (1 if lo_r > 0 else 0)
        lasts[row] = hi_q
        long_q, long_r = long_q + long_whole, long_r + long_rest
        if long_r >= long_dy:
            long_q, long_r = long_q + 1, long_r - long_dy
        short_q, short_r = short_q + short_whole, short_r + short_rest
        if short_r >= short_dy:
            short_q, short_r = short_q + 1, short_r - short_dy


@numba.njit(cache=True, nogil=True)
def _fill_triangles(out, xy, simplices, values):
    """Write each triangle's linear interpolant into ``out`` (H x W, pre-filled with 1)."""
    firsts = np.empty(out.shape[0] + 1, np.int64)
    lasts = np.empty(out.shape[0] + 1, np.int64)
    for t in range(simplices.shape[0]):
        x0, y0, x1, y1, x2, y2, v0, gx, gy, flat = _triangle_plane(xy, simplices, values, t)
        if flat:
            continue  # Qhull's triangulated output may hold flat slivers; they cover no pixel of their own
        _triangle_spans(x0, y0, x1, y1, x2, y2, firsts, lasts)
        for row in range(y2 - y0 + 1):
            base = v0 + gy * row
            line = out[y0 + row]
            for x in range(firsts[row], lasts[row] + 1):
                line[x] = base + gx * (x - x0)


@numba.njit(cache=True, nogil=True)
def _span_lines(xy, simplices, values, height):
    """For the tensor path: every covered row of every triangle as (row, first column, pixel count) and the
    interpolant along it (value at the first pixel, slope per pixel)."""
    n_rows = 0
    for t in range(simplices.shape[0]):
        i0, i1, i2 = _sorted_by_row(xy, simplices, t)
        n_rows += xy[i2, 1] - xy[i0, 1] + 1
    ints = np.empty((n_rows, 3), np.int64)
    lines = np.empty((n_rows, 2), np.float64)
    firsts = np.empty(height + 1, np.int64)
    lasts = np.empty(height + 1, np.int64)
    k = 0
    for t in range(simplices.shape[0]):
        x0, y0, x1, y1, x2, y2, v0, gx, gy, flat = _triangle_plane(xy, simplices, values, t)
        if flat:
            continue  # Qhull's triangulated output may hold flat slivers; they cover no pixel of their own
        _triangle_spans(x0, y0, x1, y1, x2, y2, firsts, lasts)
        for row in range(y2 - y0 + 1):
            first, last = firsts[row], lasts[row]
            if last >= first:
                ints[k, 0], ints[k, 1], ints[k, 2] = y0 + row, first, last - first + 1
                lines[k, 0], lines[k, 1] = v0 + gx * (first - x0) + gy * row, gx
                k += 1
    return ints[:k], lines[:k]


# ---------------------------------------------------------------------------------------------- numpy path


def interpolate_knots(knots: Knots, shape: tuple[int, int], *, match_griddata_ties: bool = False) -> ScaffoldResult:
    """The scaffold of ``knots`` over an H x W image: griddata-linear inside the hull, 1.0 outside.
    ``match_griddata_ties=True``: split cocircular knots as griddata does (see the module notes)."""
    height, width = shape
    inside = (knots.xy >= 0).all() and (knots.xy[:, 0] < width).all() and (knots.xy[:, 1] < height).all()
    if not inside:
        raise InputError(f"scaffold knots: every knot must lie inside the {width} x {height} image")
    out = np.ones((height, width), np.float32)
    simplices, status = _triangulate(knots.xy, match_griddata_ties)
    if status == ScaffoldStatus.OK:
        _fill_triangles(out, knots.xy, simplices, knots.values)
    return ScaffoldResult(scale_map=out, n_knots=len(knots), status=status)


def scaffold_result(
    ga_inv: np.ndarray, sparse_inv: np.ndarray, valid: np.ndarray, *, match_griddata_ties: bool = False
) -> ScaffoldResult:
    """Scaffold of one frame with its degenerate-case flag."""
    knots = knots_from_maps(ga_inv, sparse_inv, valid)
    return interpolate_knots(knots, np.shape(ga_inv), match_griddata_ties=match_griddata_ties)


def scaffold(
    ga_inv: np.ndarray, sparse_inv: np.ndarray, valid: np.ndarray, *, match_griddata_ties: bool = False
) -> np.ndarray:
    """Public API: H x W float32 scale map (1.0 outside the knots' convex hull; all ones when degenerate).
    ``match_griddata_ties=True`` reproduces griddata's split of cocircular knots with Qhull (module notes)."""
    return scaffold_result(ga_inv, sparse_inv, valid, match_griddata_ties=match_griddata_ties).scale_map


def robust_knots(knots: Knots, neighbours: int) -> Knots:
    """Each knot's value replaced by the median of the log values of its ``neighbours`` nearest knots (itself
    included; Euclidean pixel distance, ties by index), exponentiated (module notes). 1: the knots themselves."""
    if neighbours == 1 or len(knots) < 2:
        return knots
    k = min(neighbours, len(knots))
    _, nearest = cKDTree(knots.xy).query(knots.xy, k=k)
    return Knots(xy=knots.xy, values=np.exp(np.median(np.log(knots.values)[nearest], axis=1)))


@dataclass(frozen=True)
class ScaffoldOptions:
    """How the SML's scaffolding departs from the paper's (the defaults: not at all).

    reach: image widths an anchor's scale reaches beyond the hull (``reach_beyond_hull``); 0: 1 outside it.
    neighbours: each knot's value is the median over its N nearest knots (``robust_knots``); 1: its own.
    """

    reach: float = 0.0
    neighbours: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "reach", positive_number(self.reach, "scaffold_reach", allow_zero=True))
        positive_int(self.neighbours, "scaffold_neighbours")

    @property
    def paper(self) -> bool:
        return self.reach == 0 and self.neighbours == 1

    def describe(self) -> str:
        """How the scaffolding departs from the paper's, in words (eval's and the studies' notes)."""
        parts = [f"each knot the median of its {self.neighbours} nearest"] if self.neighbours > 1 else []
        parts += [f"anchors reaching {self.reach:g} image widths past the hull"] if self.reach > 0 else []
        return ", ".join(parts) or "the paper's"


def reach_beyond_hull(scale_map: np.ndarray, knots: Knots, reach: float) -> np.ndarray:
    """``scale_map`` (1 outside the knots' hull) with each outside pixel given its nearest knot's value relaxed
    towards 1 over ``reach`` image widths (module notes). reach 0, or a degenerate set of knots: the map itself."""
    height, width = scale_map.shape
    if reach == 0 or len(knots) < MIN_KNOTS:
        return scale_map
    hull = cv2.convexHull(knots.xy.astype(np.int32))
    if cv2.contourArea(hull) == 0:  # collinear knots: the fast path's map is all ones (no hull), leave it so
        return scale_map
    inside = np.zeros((height, width), np.uint8)
    cv2.fillConvexPoly(inside, hull, 1)  # the closed hull: its boundary pixels are inside, as the fast path's
    # Exact Euclidean distance to the nearest knot pixel and that pixel (the zeros of `free`).
    free = np.ones((height, width), bool)
    free[knots.xy[:, 1], knots.xy[:, 0]] = False
    at = np.zeros((height, width), np.float64)
    at[knots.xy[:, 1], knots.xy[:, 0]] = knots.values
    distance, (rows, cols) = distance_transform_edt(free, return_indices=True)
    nearest = at[rows, cols]
    relaxed = 1.0 + (nearest - 1.0) * np.exp(-distance / (reach * width))
    return np.where(inside.astype(bool), scale_map, relaxed).astype(np.float32)


def scaffold_reference(ga_inv: np.ndarray, sparse_inv: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """VI-Depth's own scaffolding (scipy griddata at every pixel): the slow baseline the fast path must equal.

    Frames griddata cannot triangulate (fewer than 3 knots, all collinear) give all ones, as in the fast path.
    """
    knots = knots_from_maps(ga_inv, sparse_inv, valid)
    height, width = np.shape(ga_inv)
    grid_rows, grid_cols = np.mgrid[0:height, 0:width]
    try:
        out = griddata(knots.xy, knots.values, (grid_cols, grid_rows), method="linear", fill_value=1.0)
    except (QhullError, ValueError):
        return np.ones((height, width), np.float32)
    return out.astype(np.float32)


# ---------------------------------------------------------------------------------------------- torch path


def _fill_spans(out, span_ints: np.ndarray, span_lines: np.ndarray) -> None:
    """Write row spans into the flat float32 tensor ``out`` on its own device: span s covers pixels
    ``span_ints[s, 0] + j`` for j < ``span_ints[s, 1]``, with value ``span_lines[s, 0] + span_lines[s, 1] * j``."""
    device = out.device
    n_pixels = int(span_ints[:, 1].sum())
    # Indices fit int32 below 2**31 (pixels per batch, and span pixels, shared edges counted twice); values go
    # in float32: each span's value at its first pixel comes from the CPU in float64 and slope * j stays within
    # the triangle's value range, so rounding stays near float32's 6e-8 relative.
    index_dtype = torch.int32 if max(out.numel(), n_pixels) < 2**31 else torch.int64
    ints = torch.from_numpy(span_ints).to(device=device, dtype=index_dtype)
    lines = torch.from_numpy(span_lines.astype(np.float32)).to(device)
    start, count = ints[:, 0], ints[:, 1]
    # Pixel k of the concatenated spans is pixel j = k - offset[s] of its span s: two gathers per pixel.
    offset = torch.cumsum(count, 0, dtype=index_dtype) - count
    span_of_pixel = torch.repeat_interleave(
        torch.arange(len(ints), device=device, dtype=index_dtype), count, output_size=n_pixels
    )
    start_offset = torch.index_select(torch.stack([start, offset], dim=1), 0, span_of_pixel)
    line = torch.index_select(lines, 0, span_of_pixel)
    j = torch.arange(n_pixels, device=device, dtype=index_dtype) - start_offset[:, 1]
    out[start_offset[:, 0] + j] = torch.addcmul(line[:, 0], line[:, 1], j.to(torch.float32))


def scaffold_torch(ga_inv, sparse_inv, valid, *, match_griddata_ties: bool = False) -> ScaffoldBatch:
    """Scaffolds of a batch of tensors (B x H x W, or one H x W frame) on their own device.

    The triangulation and the scan conversion into row spans (each with its interpolant: value at the first
    pixel and slope) run on the CPU, where only the valid mask and the knot values are copied; the per-pixel
    fill, the bulk of the work, runs on the tensors' device (CPU tensors are filled by the numpy path's kernel).
    The frames' CPU work runs in parallel, one thread per core.
    """
    for name, t in (("ga_inv", ga_inv), ("sparse_inv", sparse_inv), ("valid", valid)):
        if not isinstance(t, torch.Tensor):
            raise InputError(f"scaffold: {name} must be a torch tensor, got {type(t).__name__}")
    one_frame = ga_inv.dim() == 2
    if one_frame:
        ga_inv, sparse_inv, valid = ga_inv[None], sparse_inv[None], valid[None]
    if ga_inv.dim() != 3:
        raise InputError(f"scaffold: expected B x H x W (or H x W) tensors, got shape {tuple(ga_inv.shape)}")
    if not (ga_inv.shape == sparse_inv.shape == valid.shape):
        raise InputError(
            "scaffold: ga_inv, sparse_inv and valid must have the same shape, got "
            f"{tuple(ga_inv.shape)}, {tuple(sparse_inv.shape)}, {tuple(valid.shape)}"
        )
    device = ga_inv.device
    batch, height, width = ga_inv.shape
    valid_np = valid.detach().cpu().numpy()
    if valid_np.dtype != bool:
        if not np.all((valid_np == 0) | (valid_np == 1)):
            raise InputError(f"scaffold: valid must be boolean or hold only 0 and 1, got dtype {valid.dtype}")
        valid_np = valid_np != 0
    # Only the knots' values cross to the CPU, gathered by their flat indices (np.nonzero's row-major order).
    knot_index = np.flatnonzero(valid_np)
    knot_index_dev = torch.from_numpy(knot_index).to(device)
    values = _knot_values(
        ga_inv.reshape(-1)[knot_index_dev].detach().cpu().numpy().astype(np.float64),
        sparse_inv.reshape(-1)[knot_index_dev].detach().cpu().numpy().astype(np.float64),
    )
    frames, pixel = np.divmod(knot_index, height * width)
    rows, cols = np.divmod(pixel, width)
    n_knots = np.bincount(frames, minlength=batch).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(n_knots)])
    on_cpu = device.type == "cpu"
    out_np = np.ones((batch, height, width), np.float32) if on_cpu else None

    def one_frame_work(b: int):
        """Frame b's triangulation, then its fill (CPU tensors: the numpy path's kernel, in place) or its spans."""
        lo, hi = starts[b], starts[b + 1]
        xy = np.column_stack([cols[lo:hi], rows[lo:hi]]).astype(np.int64)
        simplices, frame_status = _triangulate(xy, match_griddata_ties)
        if frame_status != ScaffoldStatus.OK:
            return frame_status, None
        if on_cpu:
            _fill_triangles(out_np[b], xy, simplices, values[lo:hi])
            return frame_status, None
        ints, lines = _span_lines(xy, simplices, values[lo:hi], height)
        start = b * height * width + ints[:, 0] * width + ints[:, 1]  # flat index of each span's first pixel
        return frame_status, (np.column_stack([start, ints[:, 2]]), lines)

    # Frames are independent and Qhull and the numba kernels release the GIL: one thread per core.
    workers = min(batch, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    if workers > 1:
        with ThreadPoolExecutor(workers) as pool:
            results = list(pool.map(one_frame_work, range(batch)))
    else:
        results = [one_frame_work(b) for b in range(batch)]
    status = np.array([frame_status for frame_status, _ in results], np.int8)
    spans = [frame_spans for _, frame_spans in results if frame_spans is not None]

    if on_cpu:
        out = torch.from_numpy(out_np).reshape(-1)
    else:
        out = torch.ones(batch * height * width, dtype=torch.float32, device=device)
    if spans:
        _fill_spans(out, np.concatenate([s for s, _ in spans]), np.concatenate([lines for _, lines in spans]))

    maps = out.view(batch, height, width)
    if one_frame:
        maps = maps[0]
    return ScaffoldBatch(scale_maps=maps, n_knots=n_knots, status=status)
