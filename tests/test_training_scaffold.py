import math

import numpy as np
import pytest
import torch
from scipy.interpolate import griddata
from scipy.spatial import Delaunay

from visynth.base.errors import InputError
from visynth.training import scaffold as sc
from visynth.training.delaunay import MAX_SIDE, delaunay
from visynth.training.scaffold import Knots, ScaffoldStatus


def _maps(rng, shape, n_points, clustered=False):
    height, width = shape
    ga = rng.uniform(0.2, 2.0, shape).astype(np.float32)
    valid = np.zeros(shape, bool)
    if clustered:  # VOID-like: points bunched on texture
        rows = np.clip(rng.normal(height / 2, height / 6, n_points).astype(int), 0, height - 1)
        cols = np.clip(rng.normal(width / 3, width / 8, n_points).astype(int), 0, width - 1)
        valid[rows, cols] = True
    else:
        valid.flat[rng.choice(valid.size, n_points, replace=False)] = True
    sparse = np.where(valid, ga * rng.uniform(0.5, 2.0, shape), 0.0).astype(np.float32)
    return ga, sparse, valid


def _hull_boundary(xy, shape):
    """Pixels exactly on the knots' convex hull (integer lattice points of each hull edge)."""
    boundary = np.zeros(shape, bool)
    for a, b in Delaunay(xy.astype(float)).convex_hull:
        d = xy[b] - xy[a]
        g = math.gcd(abs(int(d[0])), abs(int(d[1])))
        for k in range(g + 1):
            x, y = xy[a] + d // g * k
            boundary[y, x] = True
    return boundary


def _assert_matches_griddata(fast, reference, xy, values):
    # griddata decides pixels exactly on the hull boundary by floating-point rounding in its directed walk
    # and now and then returns the fill value there (even at a knot). Everywhere else: equal. Where it
    # did, the fast value must be the interpolant of the (closed) hull triangle holding the pixel.
    diff = np.abs(fast - reference) > 1e-5
    if diff.any():
        boundary = _hull_boundary(xy, fast.shape)
        assert np.all(boundary[diff]) and np.all(reference[diff] == 1.0)
        tri = Delaunay(xy.astype(float))
        rows, cols = np.nonzero(diff)
        pixels = np.column_stack([cols, rows]).astype(float)
        simplex = tri.find_simplex(pixels, tol=1e-9)
        assert np.all(simplex >= 0)
        transform = tri.transform[simplex]
        bary = np.einsum("nij,nj->ni", transform[:, :2], pixels - transform[:, 2])
        bary = np.column_stack([bary, 1 - bary.sum(axis=1)])
        expected = np.sum(bary * values[tri.simplices[simplex]], axis=1)
        np.testing.assert_allclose(fast[diff], expected, rtol=1e-6)


@pytest.mark.parametrize(
    "shape, n_points, clustered, seed",
    [
        ((48, 64), 3, False, 0),
        ((48, 64), 7, False, 1),
        ((60, 80), 40, True, 2),
        ((120, 160), 150, False, 3),
        ((120, 160), 500, True, 4),
        ((480, 640), 1500, False, 5),
    ],
)
def test_fast_paths_equal_griddata_on_random_inputs(shape, n_points, clustered, seed):
    rng = np.random.default_rng(seed)
    ga, sparse, valid = _maps(rng, shape, n_points, clustered)
    knots = sc.knots_from_maps(ga, sparse, valid)
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    reference = griddata(knots.xy, knots.values, (cols, rows), method="linear", fill_value=1.0)
    fast = sc.scaffold(ga, sparse, valid, match_griddata_ties=True)
    assert fast.dtype == np.float32 and fast.shape == shape
    _assert_matches_griddata(fast, reference, knots.xy, knots.values)
    on_torch = sc.scaffold_torch(
        torch.from_numpy(ga), torch.from_numpy(sparse), torch.from_numpy(valid), match_griddata_ties=True
    )
    assert on_torch.scale_maps.dtype == torch.float32 and tuple(on_torch.scale_maps.shape) == shape
    _assert_matches_griddata(on_torch.scale_maps.numpy(), reference, knots.xy, knots.values)
    np.testing.assert_allclose(sc.scaffold_reference(ga, sparse, valid), reference.astype(np.float32))


def test_knots_are_sparse_over_ga_and_the_map_passes_through_them():
    rng = np.random.default_rng(10)
    ga, sparse, valid = _maps(rng, (40, 50), 30)
    knots = sc.knots_from_maps(ga, sparse, valid)
    rows, cols = np.nonzero(valid)
    np.testing.assert_array_equal(knots.xy, np.column_stack([cols, rows]))  # (column, row), row-major order
    np.testing.assert_allclose(knots.values, sparse[valid].astype(np.float64) / ga[valid], rtol=1e-12)
    result = sc.scaffold_result(ga, sparse, valid)
    assert result.status == ScaffoldStatus.OK and result.n_knots == 30 and not result.fallback
    np.testing.assert_allclose(result.scale_map[valid], knots.values, rtol=1e-6)


def test_a_plane_is_reproduced_exactly_inside_the_hull_and_one_outside():
    # Knots on the rectangle 2..12 x 2..9 (its corners are cocircular) plus interior points, sampled from
    # a plane: linear interpolation reproduces the plane on the closed rectangle, whatever the triangulation.
    xy = np.array([[2, 2], [12, 2], [12, 9], [2, 9], [5, 4], [9, 7], [7, 3]], np.int64)
    plane = lambda x, y: 0.8 + 0.03 * x - 0.05 * y  # noqa: E731
    result = sc.interpolate_knots(Knots(xy=xy, values=plane(xy[:, 0], xy[:, 1]).astype(np.float64)), (12, 16))
    rows, cols = np.mgrid[0:12, 0:16]
    inside = (cols >= 2) & (cols <= 12) & (rows >= 2) & (rows <= 9)
    np.testing.assert_allclose(result.scale_map[inside], plane(cols, rows)[inside], rtol=1e-6)
    assert np.all(result.scale_map[~inside] == 1.0)


def test_pixels_on_the_hull_boundary_and_on_inner_edges():
    # Right triangle (0,0), (10,0), (0,10) and a fourth knot (10,10): the hypotenuse x + y = 10 is an inner
    # edge, the legs and the far sides are the hull.
    xy = np.array([[0, 0], [10, 0], [0, 10], [10, 10]], np.int64)
    values = np.array([1.0, 2.0, 3.0, 5.0])
    scale_map = sc.interpolate_knots(Knots(xy=xy, values=values), (12, 12)).scale_map
    # On the hull edge y = 0 between (0,0) and (10,0): 1 + x/10.
    np.testing.assert_allclose(scale_map[0, :11], 1.0 + np.arange(11) / 10.0, rtol=1e-6)
    # On the hull edge x = 10 between (10,0) and (10,10): 2 + 3 y/10.
    np.testing.assert_allclose(scale_map[:11, 10], 2.0 + 3.0 * np.arange(11) / 10.0, rtol=1e-6)
    # The corners are cocircular; whichever diagonal Qhull took, we must have taken the same one as griddata.
    rows, cols = np.mgrid[0:12, 0:12]
    reference = griddata(xy, values, (cols, rows), method="linear", fill_value=1.0)
    _assert_matches_griddata(scale_map, reference, xy, values)
    # Just outside the hull: identity.
    assert np.all(scale_map[11, :] == 1.0) and np.all(scale_map[:, 11] == 1.0)


def test_thin_triangles_cover_exactly_the_pixels_inside_them():
    # One triangle per case, values far above 1 so coverage shows; inside = all three integer edge
    # functions >= 0 (closed triangle), computed independently of the scan conversion.
    rng = np.random.default_rng(14)
    rows, cols = np.mgrid[0:48, 0:640]
    for _ in range(40):
        xy = np.column_stack([rng.integers(0, 640, 3), rng.integers(0, 48, 3)]).astype(np.int64)
        (ax, ay), (bx, by), (cx, cy) = xy
        area2 = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if area2 == 0:
            continue
        sign = 1 if area2 > 0 else -1
        edges = [
            sign * ((q[0] - p[0]) * (rows - p[1]) - (q[1] - p[1]) * (cols - p[0]))
            for p, q in ((xy[0], xy[1]), (xy[1], xy[2]), (xy[2], xy[0]))
        ]
        inside = (edges[0] >= 0) & (edges[1] >= 0) & (edges[2] >= 0)
        scale_map = sc.interpolate_knots(Knots(xy=xy, values=np.array([5.0, 6.0, 7.0])), (48, 640)).scale_map
        np.testing.assert_array_equal(scale_map > 4.0, inside)
        assert np.all(scale_map[inside] >= 5.0 - 1e-6) and np.all(scale_map[inside] <= 7.0 + 1e-6)


def test_a_hull_knot_keeps_its_value_where_griddata_rounds_it_outside():
    # With these knots (scipy 1.17) griddata returns the fill value 1.0 at the hull knot (53, 38) itself:
    # its walk tests that pixel against a rounding-sized negative barycentric coordinate. The hull is
    # closed: the scaffold there is the knot's own value.
    xy = np.array([[24, 9], [28, 32], [33, 10], [49, 15], [7, 27], [14, 12], [53, 38]], np.int64)
    values = np.linspace(0.5, 2.0, 7)
    scale_map = sc.interpolate_knots(Knots(xy=xy, values=values), (40, 60)).scale_map
    np.testing.assert_allclose(scale_map[xy[:, 1], xy[:, 0]], values, rtol=1e-6)
    rows, cols = np.mgrid[0:40, 0:60]
    reference = griddata(xy, values, (cols, rows), method="linear", fill_value=1.0)
    _assert_matches_griddata(scale_map, reference, xy, values)


def test_inner_edge_pixels_take_the_edge_interpolation():
    # A flat kite (not cocircular): the Delaunay diagonal is the short one, (6,0)-(6,8) ((6,8) lies inside
    # the circumcircle of the other split); pixels on it interpolate between those two knots only.
    xy = np.array([[0, 5], [6, 0], [12, 5], [6, 8]], np.int64)
    values = np.array([1.0, 4.0, 2.0, -3.0])
    scale_map = sc.interpolate_knots(Knots(xy=xy, values=values), (10, 14)).scale_map
    np.testing.assert_allclose(scale_map[:9, 6], 4.0 - 7.0 * np.arange(9) / 8.0, rtol=1e-6)
    rows, cols = np.mgrid[0:10, 0:14]
    reference = griddata(xy, values, (cols, rows), method="linear", fill_value=1.0)
    _assert_matches_griddata(scale_map, reference, xy, values)


@pytest.mark.parametrize("same_value", [True, False])
def test_duplicate_knots_follow_griddata(same_value):
    rng = np.random.default_rng(11)
    xy = rng.integers(0, 30, (25, 2)).astype(np.int64)
    xy = np.concatenate([xy, xy[:5]])  # five positions given twice
    values = rng.uniform(0.5, 2.0, len(xy))
    if same_value:
        values[25:] = values[:5]
    result = sc.interpolate_knots(Knots(xy=xy, values=values), (30, 30))
    rows, cols = np.mgrid[0:30, 0:30]
    reference = griddata(xy, values, (cols, rows), method="linear", fill_value=1.0)
    _assert_matches_griddata(result.scale_map, reference, xy, values)
    assert result.status == ScaffoldStatus.OK and result.n_knots == 30


@pytest.mark.parametrize(
    "xy, status",
    [
        (np.zeros((0, 2), np.int64), ScaffoldStatus.TOO_FEW_POINTS),
        (np.array([[3, 4], [7, 1]], np.int64), ScaffoldStatus.TOO_FEW_POINTS),
        (np.array([[1, 1], [3, 3], [5, 5], [9, 9]], np.int64), ScaffoldStatus.COLLINEAR),
        (np.array([[2, 7], [5, 7], [9, 7]], np.int64), ScaffoldStatus.COLLINEAR),
        (np.array([[4, 4], [4, 4], [4, 4]], np.int64), ScaffoldStatus.COLLINEAR),
        (np.array([[4, 4], [4, 4], [8, 1]], np.int64), ScaffoldStatus.COLLINEAR),
    ],
)
def test_degenerate_knots_give_identity_and_a_flag(xy, status):
    values = np.linspace(0.5, 2.0, len(xy))
    result = sc.interpolate_knots(Knots(xy=xy, values=values), (10, 12))
    assert result.status == status and result.fallback
    assert result.scale_map.dtype == np.float32 and np.all(result.scale_map == 1.0)
    ga = np.ones((10, 12), np.float32)
    sparse = np.zeros_like(ga)
    valid = np.zeros(ga.shape, bool)
    valid[xy[:, 1], xy[:, 0]] = True
    sparse[valid] = 1.5
    assert np.all(sc.scaffold(ga, sparse, valid) == 1.0)
    assert np.all(sc.scaffold_reference(ga, sparse, valid) == 1.0)
    batch = sc.scaffold_torch(torch.from_numpy(ga), torch.from_numpy(sparse), torch.from_numpy(valid))
    assert bool(batch.fallback[0]) and torch.all(batch.scale_maps == 1.0)


def test_torch_batch_equals_the_numpy_path_per_frame():
    rng = np.random.default_rng(12)
    frames = [_maps(rng, (36, 48), n) for n in (25, 2, 60)]  # the middle frame is degenerate
    ga, sparse, valid = (np.stack(parts) for parts in zip(*frames))
    batch = sc.scaffold_torch(torch.from_numpy(ga), torch.from_numpy(sparse), torch.from_numpy(valid))
    assert tuple(batch.scale_maps.shape) == (3, 36, 48)
    assert batch.status.tolist() == [ScaffoldStatus.OK, ScaffoldStatus.TOO_FEW_POINTS, ScaffoldStatus.OK]
    assert batch.n_knots.tolist() == [25, 2, 60]
    for i in range(3):
        np.testing.assert_allclose(batch.scale_maps[i].numpy(), sc.scaffold(ga[i], sparse[i], valid[i]), atol=1e-6)


def test_bad_input_raises_input_error():
    rng = np.random.default_rng(13)
    ga, sparse, valid = _maps(rng, (20, 30), 12)
    with pytest.raises(InputError, match="same shape"):
        sc.scaffold(ga, sparse[:, :-1], valid[:, :-1])
    bad = sparse.copy()
    bad[valid] = np.nan
    with pytest.raises(InputError, match="sparse_inv .* NaN/inf"):
        sc.scaffold(ga, bad, valid)
    bad = ga.copy()
    bad[valid] = 0.0
    with pytest.raises(InputError, match="ga_inv .* <= 0"):
        sc.scaffold(bad, sparse, valid)
    with pytest.raises(InputError, match="valid"):
        sc.scaffold(ga, sparse, valid * 3)
    with pytest.raises(InputError, match="inside the 30 x 20 image"):
        sc.interpolate_knots(Knots(xy=np.array([[0, 0], [30, 0], [0, 5]], np.int64), values=np.ones(3)), (20, 30))
    with pytest.raises(InputError, match="NaN/inf"):
        Knots(xy=np.zeros((2, 2), np.int64), values=np.array([1.0, np.inf]))
    with pytest.raises(InputError, match="ga_inv .* <= 0"):
        sc.scaffold_torch(torch.from_numpy(np.zeros_like(ga)), torch.from_numpy(sparse), torch.from_numpy(valid))
    with pytest.raises(InputError, match="same shape"):
        sc.scaffold_torch(torch.from_numpy(ga), torch.from_numpy(sparse[:-1]), torch.from_numpy(valid))


def test_own_ties_equal_griddata_outside_cocircular_groups_and_interpolate_our_delaunay_inside():
    import matplotlib.tri as mtri

    rng = np.random.default_rng(21)
    shape = (240, 320)
    ga, sparse, valid = _maps(rng, shape, 1200)
    knots = sc.knots_from_maps(ga, sparse, valid)
    simplices, has_tie = delaunay(knots.xy)
    assert has_tie  # this density on integer pixels: cocircular knots are all but certain
    own = sc.scaffold(ga, sparse, valid)  # the default: our own split, no Qhull
    assert np.array_equal(own, sc.scaffold(ga, sparse, valid, match_griddata_ties=False))
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    reference = griddata(knots.xy, knots.values, (cols, rows), method="linear", fill_value=1.0)
    region = sc.cocircular_region(knots.xy, simplices, shape)
    assert 0 < region.sum() < 0.2 * region.size
    outside = np.where(region, 0.0, own), np.where(region, 0.0, reference)
    _assert_matches_griddata(outside[0].astype(np.float32), outside[1], knots.xy, knots.values)
    # Inside too it is linear interpolation over a Delaunay triangulation: ours, evaluated by matplotlib.
    interpolator = mtri.LinearTriInterpolator(
        mtri.Triangulation(knots.xy[:, 0], knots.xy[:, 1], simplices), knots.values
    )
    theirs = interpolator(cols.astype(float), rows.astype(float))
    found = ~np.ma.getmaskarray(theirs)
    assert found[region].mean() > 0.95
    np.testing.assert_allclose(own[found], theirs.data[found], rtol=1e-5, atol=1e-6)
    # And match_griddata_ties=True keeps griddata's own split there.
    exact = sc.scaffold(ga, sparse, valid, match_griddata_ties=True)
    _assert_matches_griddata(exact, reference, knots.xy, knots.values)


def test_qhull_runs_only_for_frames_whose_delaunay_is_not_unique(monkeypatch):
    calls = []
    real = sc.Delaunay
    monkeypatch.setattr(sc, "Delaunay", lambda points: calls.append(len(points)) or real(points))
    square = np.array([[0, 0], [8, 0], [8, 8], [0, 8], [3, 20]], np.int64)  # the square's corners are cocircular
    kite = np.array([[0, 5], [6, 0], [12, 5], [6, 8], [3, 20]], np.int64)
    values = np.linspace(0.5, 2.0, 5)
    sc.interpolate_knots(Knots(xy=kite, values=values), (24, 16), match_griddata_ties=True)
    assert calls == []
    sc.interpolate_knots(Knots(xy=square, values=values), (24, 16))  # the default never calls Qhull
    assert calls == []
    sc.interpolate_knots(Knots(xy=square, values=values), (24, 16), match_griddata_ties=True)
    assert calls == [5]


def test_device_span_fill_equals_the_cpu_kernel():
    # The fill scaffold_torch uses on GPUs, run here on CPU tensors: spans + per-pixel gathers, same values.
    rng = np.random.default_rng(22)
    for n_points in (30, 400):
        ga, sparse, valid = _maps(rng, (60, 80), n_points)
        knots = sc.knots_from_maps(ga, sparse, valid)
        simplices, _ = sc._triangulate(knots.xy)
        expected = np.ones((60, 80), np.float32)
        sc._fill_triangles(expected, knots.xy, simplices, knots.values)
        ints, lines = sc._span_lines(knots.xy, simplices, knots.values, 60)
        out = torch.ones(60 * 80, dtype=torch.float32)
        sc._fill_spans(out, np.column_stack([ints[:, 0] * 80 + ints[:, 1], ints[:, 2]]), lines)
        np.testing.assert_allclose(out.view(60, 80).numpy(), expected, rtol=2e-6, atol=2e-6)


def test_images_wider_than_the_exact_predicates_allow_go_to_qhull(monkeypatch):
    calls = []
    real = sc.Delaunay
    monkeypatch.setattr(sc, "Delaunay", lambda points: calls.append(len(points)) or real(points))
    rng = np.random.default_rng(23)
    width = MAX_SIDE + 100
    xy = np.column_stack([rng.choice(width, 12, replace=False), rng.integers(0, 6, 12)]).astype(np.int64)
    xy[0] = (width - 1, 3)  # beyond MAX_SIDE
    values = rng.uniform(0.5, 2.0, 12)
    scale_map = sc.interpolate_knots(Knots(xy=xy, values=values), (6, width), match_griddata_ties=False).scale_map
    assert calls == [12]
    rows, cols = np.mgrid[0:6, 0:width]
    reference = griddata(xy, values, (cols, rows), method="linear", fill_value=1.0)
    _assert_matches_griddata(scale_map, reference, xy, values)


def test_reach_beyond_hull_relaxes_the_nearest_knot_to_one_and_keeps_the_inside():
    """Outside the hull: 1 + (v_nearest - 1) exp(-d / (reach W)), d the exact Euclidean distance to that knot;
    inside: the paper's map; reach 0 and degenerate knots: the map itself."""
    xy = np.array([[10, 10], [30, 10], [10, 30], [30, 30]], np.int64)
    knots = Knots(xy, np.array([2.0, 3.0, 0.5, 1.5]))
    height, width = 48, 64
    plain = sc.interpolate_knots(knots, (height, width)).scale_map
    reached = sc.reach_beyond_hull(plain, knots, 0.25)
    assert np.array_equal(reached[10:31, 10:31], plain[10:31, 10:31])
    for (row, col), knot in (((20, 31), 1), ((0, 0), 0), ((47, 0), 2), ((40, 45), 3)):
        distance = np.hypot(*(xy - [col, row]).T)
        assert int(np.argmin(distance)) == knot
        expected = 1 + (knots.values[knot] - 1) * math.exp(-distance[knot] / (0.25 * width))
        assert reached[row, col] == pytest.approx(expected, rel=1e-6)
    assert sc.reach_beyond_hull(plain, knots, 0.0) is plain
    line = Knots(np.array([[5, 5], [10, 10], [20, 20]], np.int64), np.array([2.0, 2.0, 2.0]))
    flat = sc.interpolate_knots(line, (height, width))
    assert flat.status == ScaffoldStatus.COLLINEAR
    assert np.array_equal(sc.reach_beyond_hull(flat.scale_map, line, 0.5), np.ones((height, width), np.float32))
    rng = np.random.default_rng(0)
    for _ in range(40):  # every pixel the fast path filled is inside the hull reach_beyond_hull keeps
        points = np.unique(rng.integers(0, [width, height], (int(rng.integers(3, 40)), 2)), axis=0).astype(np.int64)
        random_knots = Knots(points, rng.uniform(0.5, 2.0, len(points)))
        result = sc.interpolate_knots(random_knots, (height, width))
        filled = result.scale_map != 1
        assert np.array_equal(
            sc.reach_beyond_hull(result.scale_map, random_knots, 0.5)[filled], result.scale_map[filled]
        )


def test_robust_knots_remove_a_wrong_anchor_and_keep_a_linear_trend():
    """Each knot takes the median log value of its N nearest knots: one wrong anchor in a constant field vanishes
    from the map; on a grid, an interior knot of a log-linear field keeps its own value (its 4 axis neighbours are
    symmetric about it); N = 1 is the paper's knots."""
    cols, rows = np.meshgrid(np.arange(10, 60, 10), np.arange(10, 50, 10))
    xy = np.column_stack([cols.ravel(), rows.ravel()]).astype(np.int64)
    values = np.full(len(xy), 1.2)
    values[7] = 2.0  # a VIO landmark 67 % off, inside the grid
    knots = Knots(xy, values)
    assert sc.robust_knots(knots, 1) is knots
    robust = sc.robust_knots(knots, 5)
    assert np.array_equal(robust.xy, xy) and np.allclose(robust.values, 1.2)
    plain = sc.interpolate_knots(knots, (48, 64)).scale_map
    smooth = sc.interpolate_knots(robust, (48, 64)).scale_map
    assert plain.max() == pytest.approx(2.0) and np.allclose(smooth[10:41, 10:51], 1.2)

    trend = Knots(xy, np.exp(0.01 * xy[:, 0] - 0.02 * xy[:, 1]))
    interior = (xy[:, 0] > 10) & (xy[:, 0] < 50) & (xy[:, 1] > 10) & (xy[:, 1] < 40)
    np.testing.assert_allclose(sc.robust_knots(trend, 5).values[interior], trend.values[interior], rtol=1e-12)
    two = Knots(xy[:2], np.array([1.0, 4.0]))  # fewer knots than neighbours: the median of them all
    np.testing.assert_allclose(sc.robust_knots(two, 7).values, [2.0, 2.0])


def test_scaffold_options_are_validated():
    assert sc.ScaffoldOptions().paper and not sc.ScaffoldOptions(0.0, 7).paper
    assert sc.ScaffoldOptions().describe() == "the paper's"
    assert sc.ScaffoldOptions(0.5, 5).describe() == (
        "each knot the median of its 5 nearest, anchors reaching 0.5 image widths past the hull"
    )
    for bad in (0, -3, True, 2.5, "7"):
        with pytest.raises(InputError, match="scaffold_neighbours: expected an integer >= 1"):
            sc.ScaffoldOptions(0.0, bad)
    with pytest.raises(InputError, match="scaffold_reach: expected a number >= 0"):
        sc.ScaffoldOptions(-1.0, 1)
