"""training.delaunay: exact Delaunay triangulations of integer points, and the exact cocircularity flag."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from visynth.training.delaunay import MAX_SIDE, delaunay


def _orient(a, b, c):
    return int((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _incircle(a, b, c, d):
    """Python integers: exact whatever the size, independent of the module's int64 predicate."""
    rows = [[int(p[0] - d[0]), int(p[1] - d[1])] for p in (a, b, c)]
    rows = [[x, y, x * x + y * y] for x, y in rows]
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
    return a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0)


def _assert_delaunay(xy, simplices, has_tie):
    """A triangulation of every point, of the whole hull, Delaunay on every edge, and the tie flag exact."""
    n = len(xy)
    assert all(_orient(*xy[t]) > 0 for t in simplices), "every triangle counter-clockwise, none flat"
    assert set(simplices.ravel().tolist()) == set(range(n)), "every point is a vertex"
    area2 = sum(_orient(*xy[t]) for t in simplices)
    assert area2 / 2 == pytest.approx(ConvexHull(xy.astype(float)).volume, abs=1e-9), "the triangles tile the hull"
    opposite = {}
    for t in simplices:
        for k in range(3):
            opposite[(t[(k + 1) % 3], t[(k + 2) % 3])] = (t, t[k])
    boundary = [edge for edge in opposite if edge[::-1] not in opposite]
    assert len(simplices) == 2 * n - 2 - len(boundary), "Euler: a triangulation, no holes or overlaps"
    ties = 0
    for (a, b), (t, _) in opposite.items():
        if (b, a) in opposite:
            power = _incircle(*xy[t], xy[opposite[(b, a)][1]])
            assert power <= 0, "locally Delaunay on every interior edge, hence globally Delaunay"
            ties += power == 0
    assert has_tie == (ties > 0)


def _random_pixels(rng, n, shape=(480, 640)):
    flat = np.sort(rng.choice(shape[0] * shape[1], n, replace=False))
    rows, cols = np.divmod(flat, shape[1])
    return np.column_stack([cols, rows]).astype(np.int64)


def _triangle_set(xy, simplices):
    return {tuple(sorted(t)) for t in simplices.tolist() if _orient(*xy[t]) != 0}


@pytest.mark.parametrize("n_points", [3, 4, 12, 150, 500])
def test_random_pixels_are_triangulated_as_qhull_does_when_the_delaunay_is_unique(n_points):
    rng = np.random.default_rng(n_points)
    unique = 0
    for _ in range(12):
        xy = _random_pixels(rng, n_points)
        simplices, has_tie = delaunay(xy)
        _assert_delaunay(xy, simplices, has_tie)
        if not has_tie:  # a unique Delaunay triangulation: Qhull's (its flat slivers aside) is the same
            assert _triangle_set(xy, simplices) == _triangle_set(xy, Delaunay(xy.astype(float)).simplices)
            unique += 1
    assert unique >= 6


def test_cocircular_knots_are_flagged_and_split_validly():
    lattice = np.array([(x, y) for y in range(0, 40, 5) for x in range(0, 50, 5)], np.int64)  # all squares tie
    rings = [(x + 60, y + 60) for x in range(-50, 51) for y in range(-50, 51) if x * x + y * y in (625, 2500)]
    rings = np.array(rings + [(60, 60)], np.int64)  # integer points on two circles, and their centre
    for xy in (lattice, rings):
        simplices, has_tie = delaunay(xy)
        assert has_tie
        _assert_delaunay(xy, simplices, has_tie)


@pytest.mark.parametrize(
    "xy",
    [
        [(i, 2 * i) for i in range(30)] + [(10, 3)],  # a line, then one point off it
        [(10, 3)] + [(i, 2 * i) for i in range(30)],  # the point off the line first
        [(i, 0) for i in range(20)] + [(i, 7) for i in range(0, 20, 3)],  # two parallel lines
        [(0, y) for y in range(0, 48, 3)]
        + [(63, y) for y in range(0, 48, 4)]
        + [(x, 0) for x in range(1, 63, 5)]
        + [(x, 47) for x in range(2, 63, 7)]
        + [(20, 20), (40, 30)],  # many collinear points on the hull
    ],
)
def test_collinear_runs_inside_and_on_the_hull(xy):
    xy = np.array(xy, np.int64)
    simplices, has_tie = delaunay(xy)
    _assert_delaunay(xy, simplices, has_tie)


def test_small_dense_point_sets():
    rng = np.random.default_rng(7)
    for _ in range(150):
        side = int(rng.integers(3, 10))
        xy = np.unique(rng.integers(0, side, (int(rng.integers(3, 50)), 2)), axis=0).astype(np.int64)
        simplices, has_tie = delaunay(xy)
        if len(simplices):
            _assert_delaunay(xy, simplices, has_tie)
        else:
            assert np.linalg.matrix_rank(xy[1:] - xy[0]) < 2  # no triangle only when all are on one line


def test_degenerate_and_bad_input():
    assert delaunay(np.array([(0, 0), (5, 5), (9, 9)]))[0].shape == (0, 3)  # collinear: no triangle
    assert delaunay(np.array([(0, 0), (5, 5)]))[0].shape == (0, 3)
    with pytest.raises(ValueError, match="repeated"):
        delaunay(np.array([(0, 0), (5, 0), (0, 5), (5, 0)]))
    with pytest.raises(ValueError, match="coordinates"):
        delaunay(np.array([(0, 0), (MAX_SIDE, 0), (0, 5)]))
    with pytest.raises(ValueError, match="n x 2"):
        delaunay(np.zeros((4, 3), np.int64))


def test_largest_coordinates_do_not_overflow():
    # Nearly cocircular points spread over the whole allowed square: the int64 predicate must still be exact.
    rng = np.random.default_rng(3)
    xy = np.unique(rng.integers(0, MAX_SIDE, (60, 2)), axis=0).astype(np.int64)
    xy = np.concatenate([xy, [(0, 0), (MAX_SIDE - 1, 0), (0, MAX_SIDE - 1), (MAX_SIDE - 1, MAX_SIDE - 1)]])
    simplices, has_tie = delaunay(np.unique(xy, axis=0))
    _assert_delaunay(np.unique(xy, axis=0), simplices, has_tie)
