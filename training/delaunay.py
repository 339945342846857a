"""Delaunay triangulation of integer pixel positions, in exact integer arithmetic (numba).

Scaffolding knots sit on integer pixels, so both predicates below are exact in int64 (image sides up to
``MAX_SIDE``): ``orient`` (twice a triangle's signed area) and ``incircle`` (the lifted-paraboloid determinant,
> 0 when d is strictly inside the circle through ccw a, b, c). That makes two things cheap that Qhull cannot
give us: a triangulation ~10x faster than a Qhull call, and an exact answer to "is the Delaunay triangulation
of these points unique?". It is unique unless two adjacent triangles are cocircular (``incircle == 0`` across
their shared edge); when it is unique, every correct Delaunay code, Qhull included, returns these triangles.

Algorithm: Bowyer-Watson insertion with ghost triangles (a hull edge joined to a vertex at infinity), so
points outside the current hull need no super-triangle (Cheng, Dey & Shewchuk, "Delaunay Mesh Generation",
ch. 3). Each point is located by a visibility walk from the last new triangle (it terminates on a Delaunay
triangulation); points are inserted in Hilbert-curve order so that walks stay short. The cavity is every
triangle whose circumcircle holds the point strictly; cocircular points therefore never enter a cavity and
keep the split the insertion order gave them.
"""

from __future__ import annotations

import numba
import numpy as np

MAX_SIDE = 16384  # coordinates below it: |incircle| < 3 * (2 * MAX_SIDE**2)**2 < 2**63, no int64 overflow
INFINITE = -1  # the ghost vertex
_UNIQUE, _TIE, _DUPLICATES = 0, 1, 2


@numba.njit(cache=True, nogil=True, inline="always")
def _orient(xy, a, b, c):
    """Twice the signed area of (a, b, c): > 0 counter-clockwise (x right, y down: clockwise on screen)."""
    return (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0])


@numba.njit(cache=True, nogil=True, inline="always")
def _incircle(xy, a, b, c, d):
    """> 0 when d is strictly inside the circumcircle of the counter-clockwise triangle (a, b, c)."""
    adx, ady = xy[a, 0] - xy[d, 0], xy[a, 1] - xy[d, 1]
    bdx, bdy = xy[b, 0] - xy[d, 0], xy[b, 1] - xy[d, 1]
    cdx, cdy = xy[c, 0] - xy[d, 0], xy[c, 1] - xy[d, 1]
    return (
        (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy)
        - (bdx * bdx + bdy * bdy) * (adx * cdy - cdx * ady)
        + (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady)
    )


@numba.njit(cache=True, nogil=True)
def _in_conflict(xy, verts, t, p):
    """Is triangle t destroyed by inserting p? Finite: p strictly inside its circumcircle. Ghost (a, b, inf):
    p strictly outside the hull edge a-b, or on the open segment a-b itself."""
    a, b, c = verts[t, 0], verts[t, 1], verts[t, 2]
    if c != INFINITE:
        return _incircle(xy, a, b, c, p) > 0
    side = _orient(xy, a, b, p)
    if side != 0:
        return side > 0
    dot = (xy[p, 0] - xy[a, 0]) * (xy[b, 0] - xy[a, 0]) + (xy[p, 1] - xy[a, 1]) * (xy[b, 1] - xy[a, 1])
    length2 = (xy[b, 0] - xy[a, 0]) ** 2 + (xy[b, 1] - xy[a, 1]) ** 2
    return 0 < dot < length2


@numba.njit(cache=True, nogil=True)
def _locate(xy, verts, nbrs, t, p):
    """A triangle in conflict with p: walk from finite triangle t towards p; a ghost when p is outside."""
    while True:
        moved = False
        for k in range(3):
            a, b = verts[t, (k + 1) % 3], verts[t, (k + 2) % 3]
            if _orient(xy, a, b, p) < 0:
                t = nbrs[t, k]
                moved = True
                break
        if not moved:
            return t  # p inside or on the boundary of t: strictly inside its circumcircle
        if verts[t, 2] == INFINITE:
            return t  # crossed a hull edge that p sees strictly: that ghost is in conflict


@numba.njit(cache=True, nogil=True)
def _insertion_order(xy):
    """Points in Hilbert-curve order: consecutive points are neighbours and the hull grows as a compact blob,
    so walks are short and a new point outside the hull sees few hull edges."""
    n = xy.shape[0]
    side = 1
    while side <= max(xy[:, 0].max(), xy[:, 1].max()):
        side *= 2
    key = np.empty(n, np.int64)
    for i in range(n):
        x, y, d = xy[i, 0], xy[i, 1], 0
        s = side // 2
        while s > 0:  # the classic bit-by-bit Hilbert index, rotating the quadrant as it descends
            rx = 1 if (x & s) > 0 else 0
            ry = 1 if (y & s) > 0 else 0
            d += s * s * ((3 * rx) ^ ry)
            if ry == 0:
                if rx == 1:
                    x, y = side - 1 - x, side - 1 - y
                x, y = y, x
            s //= 2
        key[i] = d
    return np.argsort(key)


@numba.njit(cache=True, nogil=True)
def _set_triangle(verts, nbrs, s, a, b, p, outer, next_s, prev_s):
    """Triangle (a, b, p), counter-clockwise, with its neighbours opposite p, a and b; a ghost (a or b is
    INFINITE) is rotated so that the ghost vertex comes last."""
    if a == INFINITE:
        verts[s, 0], verts[s, 1], verts[s, 2] = b, p, a
        nbrs[s, 0], nbrs[s, 1], nbrs[s, 2] = prev_s, outer, next_s
    elif b == INFINITE:
        verts[s, 0], verts[s, 1], verts[s, 2] = p, a, b
        nbrs[s, 0], nbrs[s, 1], nbrs[s, 2] = outer, next_s, prev_s
    else:
        verts[s, 0], verts[s, 1], verts[s, 2] = a, b, p
        nbrs[s, 0], nbrs[s, 1], nbrs[s, 2] = next_s, prev_s, outer


@numba.njit(cache=True, nogil=True)
def _triangulate(xy):
    """(simplices m x 3 counter-clockwise, _UNIQUE / _TIE / _DUPLICATES); m == 0 when all points are collinear
    or some are duplicates."""
    n = xy.shape[0]
    order = _insertion_order(xy)
    for j in range(1, n):  # equal points have equal Hilbert keys, so they are adjacent in this order
        if xy[order[j], 0] == xy[order[j - 1], 0] and xy[order[j], 1] == xy[order[j - 1], 1]:
            return np.empty((0, 3), np.int64), _DUPLICATES
    # A first triangle from the first point, the next one and the first one off their line.
    i0, i1 = order[0], order[1]
    first = -1
    for j in range(2, n):
        if _orient(xy, i0, i1, order[j]) != 0:
            first = j
            break
    if first < 0:
        return np.empty((0, 3), np.int64), _UNIQUE
    i2 = order[first]
    if _orient(xy, i0, i1, i2) < 0:
        i1, i2 = i2, i1

    # Every insertion turns a cavity of k triangles into k + 2: slots are recycled, so 2n suffice.
    capacity = 2 * n + 4
    verts = np.empty((capacity, 3), np.int64)
    nbrs = np.empty((capacity, 3), np.int64)
    # Triangle 0 is finite; 1..3 are the ghosts on its edges, each stored as (b, a, inf) for hull edge a -> b.
    verts[0, 0], verts[0, 1], verts[0, 2] = i0, i1, i2
    for k in range(3):
        a, b = verts[0, (k + 1) % 3], verts[0, (k + 2) % 3]
        nbrs[0, k] = 1 + k
        ghost_ending_at_a = 1 + (k + 2) % 3  # edge k is (v[k+1], v[k+2]); edge k+2 is (v[k], v[k+1])
        ghost_starting_at_b = 1 + (k + 1) % 3
        # The ghost (b, a, inf) written as its rotation (a, inf, b): opposite b lies the ghost sharing (a, inf).
        _set_triangle(verts, nbrs, 1 + k, a, INFINITE, b, ghost_ending_at_a, ghost_starting_at_b, 0)
    count = 4

    in_cavity = np.zeros(capacity, np.bool_)
    stack = np.empty(capacity, np.int64)
    cavity = np.empty(capacity, np.int64)
    edge_a = np.empty(capacity, np.int64)
    edge_b = np.empty(capacity, np.int64)
    edge_outer = np.empty(capacity, np.int64)
    slot = np.empty(capacity, np.int64)
    start_at = np.full(n + 1, -1, np.int64)  # slot of the new triangle whose boundary edge starts at a vertex
    end_at = np.full(n + 1, -1, np.int64)  # ... and ends at it; the ghost vertex is index n here
    last = 0
    for j in range(2, n):
        if j == first:
            continue
        p = order[j]
        # The conflict region is connected: grow it from the located triangle across conflicting neighbours.
        t0 = _locate(xy, verts, nbrs, last, p)
        n_cavity = 0
        stack[0] = t0
        depth = 1
        in_cavity[t0] = True
        while depth:
            depth -= 1
            t = stack[depth]
            cavity[n_cavity] = t
            n_cavity += 1
            for k in range(3):
                u = nbrs[t, k]
                if not in_cavity[u] and _in_conflict(xy, verts, u, p):
                    in_cavity[u] = True
                    stack[depth] = u
                    depth += 1
        # Its boundary, as edges (a, b) in the cavity triangles' counter-clockwise order, and what lies beyond.
        n_edges = 0
        for c in range(n_cavity):
            t = cavity[c]
            for k in range(3):
                u = nbrs[t, k]
                if not in_cavity[u]:
                    edge_a[n_edges] = verts[t, (k + 1) % 3]
                    edge_b[n_edges] = verts[t, (k + 2) % 3]
                    edge_outer[n_edges] = u
                    n_edges += 1
        for c in range(n_cavity):
            in_cavity[cavity[c]] = False
        # Star the boundary from p, in recycled slots first. Around p the new triangles form one cycle:
        # (a, b, p) meets the one starting at b across (b, p) and the one ending at a across (p, a).
        for e in range(n_edges):
            if e < n_cavity:
                slot[e] = cavity[e]
            else:
                slot[e] = count
                count += 1
            start_at[edge_a[e] if edge_a[e] != INFINITE else n] = slot[e]
            end_at[edge_b[e] if edge_b[e] != INFINITE else n] = slot[e]
        for e in range(n_edges):
            a, b, u, s = edge_a[e], edge_b[e], edge_outer[e], slot[e]
            _set_triangle(
                verts, nbrs, s, a, b, p, u, start_at[b if b != INFINITE else n], end_at[a if a != INFINITE else n]
            )
            # The outer triangle's neighbour across (a, b) is now s: the slot opposite its third vertex.
            for h in range(3):
                v = verts[u, h]
                if v != a and v != b:
                    nbrs[u, h] = s
            if a != INFINITE and b != INFINITE:
                last = s
        for e in range(n_edges):
            start_at[edge_a[e] if edge_a[e] != INFINITE else n] = -1
            end_at[edge_b[e] if edge_b[e] != INFINITE else n] = -1

    # The finite triangles; a tie is an interior edge whose far vertex lies on the circumcircle.
    m = 0
    for t in range(count):
        if verts[t, 2] != INFINITE:
            m += 1
    simplices = np.empty((m, 3), np.int64)
    status = _UNIQUE
    m = 0
    for t in range(count):
        if verts[t, 2] == INFINITE:
            continue
        simplices[m] = verts[t]
        m += 1
        for k in range(3):
            u = nbrs[t, k]
            if u > t and verts[u, 2] != INFINITE:
                far = verts[u, 0] + verts[u, 1] + verts[u, 2] - verts[t, (k + 1) % 3] - verts[t, (k + 2) % 3]
                if _incircle(xy, verts[t, 0], verts[t, 1], verts[t, 2], far) == 0:
                    status = _TIE
    return simplices, status


def delaunay(xy: np.ndarray) -> tuple[np.ndarray, bool]:
    """Delaunay triangulation of distinct integer points ``xy`` (n x 2, column then row, 0 <= x, y <
    ``MAX_SIDE``): ``(simplices, has_tie)``. Simplices are counter-clockwise rows of three indices into ``xy``
    (none when every point is on one line); ``has_tie`` says that some four points are cocircular across an
    edge, so another Delaunay triangulation splits them the other way. Raises ValueError on repeated points.
    """
    xy = np.ascontiguousarray(xy, dtype=np.int64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"delaunay: expected n x 2 points, got shape {xy.shape}")
    if xy.shape[0] < 3:
        return np.empty((0, 3), np.int64), False
    if xy.min() < 0 or xy.max() >= MAX_SIDE:
        raise ValueError(f"delaunay: coordinates must lie in [0, {MAX_SIDE}), got {xy.min()}..{xy.max()}")
    simplices, status = _triangulate(xy)
    if status == _DUPLICATES:
        raise ValueError("delaunay: some points are repeated; expected distinct points")
    return simplices, status == _TIE
