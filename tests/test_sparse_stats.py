"""Per-frame statistics against values known in closed form."""

import json
import math

import numpy as np

from visynth.sim.sparse.stats import clark_evans, frame_stats, hull_coverage, mean_nearest_neighbour

SHAPE = (100, 200)  # H, W


def test_coverage_is_the_convex_hull_area_fraction():
    triangle = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 50.0], [10.0, 10.0]])  # the 4th point is inside
    assert math.isclose(hull_coverage(triangle, SHAPE), 0.5 * 100 * 50 / (100 * 200))
    corners = np.array([[0.0, 0.0], [199.0, 0.0], [0.0, 99.0], [199.0, 99.0]])
    assert math.isclose(hull_coverage(corners, SHAPE), 199 * 99 / (100 * 200))
    assert hull_coverage(np.array([[0.0, 0.0], [5.0, 5.0], [9.0, 9.0]]), SHAPE) == 0.0  # collinear
    assert hull_coverage(np.zeros((2, 2)), SHAPE) == 0.0


def test_nearest_neighbour_and_clark_evans_of_a_lattice_and_of_random_points():
    s = 10.0
    u, v = np.meshgrid(np.arange(5, 200, s), np.arange(5, 100, s))
    lattice = np.column_stack([u.ravel(), v.ravel()])
    assert math.isclose(mean_nearest_neighbour(lattice), s)
    n = len(lattice)  # 200 points, one per 10x10 cell: R = s / (0.5 / sqrt(n / A)) = 2
    assert math.isclose(clark_evans(lattice, SHAPE), s / (0.5 / math.sqrt(n / (100 * 200))))
    assert math.isclose(clark_evans(lattice, SHAPE), 2.0)
    rng = np.random.default_rng(0)
    random = np.column_stack([rng.uniform(0, 2000, 20000), rng.uniform(0, 1000, 20000)])
    assert abs(clark_evans(random, (1000, 2000)) - 1.0) < 0.03  # Poisson points: R = 1 (edges negligible)
    assert math.isnan(clark_evans(lattice[:1], SHAPE))


def test_depth_errors_and_histogram():
    pixels = np.array([[1.0, 1.0], [50.0, 20.0], [150.0, 80.0], [20.0, 90.0]])
    depth = np.array([1.1, 2.0, 4.0, 30.0])
    gt = np.array([1.0, 2.5, 4.0, 0.0])  # the last point has no ground truth
    stats = frame_stats(pixels, depth, SHAPE, gt, depth_bins_m=np.array([0.0, 1.5, 5.0, 50.0]))
    assert stats.points == 4
    assert math.isclose(stats.abs_error_m, (0.1 + 0.5 + 0.0) / 3)
    assert math.isclose(stats.rel_error, (0.1 / 1.0 + 0.5 / 2.5 + 0.0) / 3)
    assert stats.depth_histogram == (1, 2, 1)
    record = stats.to_dict()
    json.dumps(record)
    empty = frame_stats(np.zeros((0, 2)), np.zeros(0), SHAPE, np.zeros(0))
    assert empty.points == 0 and empty.coverage == 0.0 and empty.to_dict()["mean_nn_px"] is None
    assert empty.to_dict()["abs_error_m"] is None and sum(empty.depth_histogram) == 0
