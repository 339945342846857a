"""Pattern samplers: exact densities over valid depth, reported shortfalls, seeding, pattern character."""

import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.sim.sparse.patterns import SAMPLERS, image_gradient, sample_pattern
from visynth.sim.sparse.stats import clark_evans
from visynth.sim.sparse.synthetic import random_texture

H, W = 120, 160


def textured_rgb(seed=0):
    gray = random_texture(W, np.random.default_rng(seed))[:H]
    return np.dstack([gray] * 3)


def holey_validity():
    """Valid depth with a missing block and a missing stripe (about 70% valid)."""
    valid = np.ones((H, W), bool)
    valid[20:70, 30:90] = False
    valid[:, 140:] = False
    return valid


@pytest.mark.parametrize("name", sorted(SAMPLERS))
@pytest.mark.parametrize("n", [50, 150, 500, 1500])
def test_density_is_exact_over_valid_pixels(name, n):
    valid = holey_validity()
    out = sample_pattern(name, n, valid, np.random.default_rng(1), textured_rgb())
    assert len(out) == n and out.shortfall == 0
    assert np.all(valid[out.rows, out.cols])
    assert len(np.unique(out.rows * W + out.cols)) == n


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_shortfall_is_reported_never_padded(name):
    valid = np.zeros((H, W), bool)
    valid[::12, ::16] = True  # 100 valid pixels, fewer than asked for
    if name == "lidar":
        valid[:] = False
        valid[::12, :] = True  # lidar can only use its scan lines: give every row it might hit a few pixels
        valid[:, 20:] = False
    eligible = np.count_nonzero(valid)
    rgb = textured_rgb()
    if name == "edges":
        eligible = np.count_nonzero(valid & (image_gradient(rgb) >= 8.0))
    requested = eligible + 50 if name != "lidar" else 1500
    out = sample_pattern(name, requested, valid, np.random.default_rng(2), rgb)
    assert 0 < len(out) <= eligible
    assert out.shortfall == requested - len(out)
    assert np.all(valid[out.rows, out.cols])
    assert len(np.unique(out.rows * W + out.cols)) == len(out)
    if name != "lidar":
        assert len(out) == eligible  # every eligible pixel, nothing invented


def test_edges_on_a_flat_image_finds_nothing():
    flat = np.full((H, W, 3), 90, np.uint8)
    out = sample_pattern("edges", 150, np.ones((H, W), bool), np.random.default_rng(0), flat)
    assert len(out) == 0 and out.shortfall == 150


@pytest.mark.parametrize("name", sorted(SAMPLERS))
def test_sampling_is_seeded(name):
    valid, rgb = holey_validity(), textured_rgb()
    a = sample_pattern(name, 150, valid, np.random.default_rng(7), rgb)
    b = sample_pattern(name, 150, valid, np.random.default_rng(7), rgb)
    c = sample_pattern(name, 150, valid, np.random.default_rng(8), rgb)
    np.testing.assert_array_equal(a.rows * W + a.cols, b.rows * W + b.cols)
    assert not np.array_equal(a.rows * W + a.cols, c.rows * W + c.cols)


def test_each_pattern_has_its_character():
    valid = np.ones((H, W), bool)
    rgb = textured_rgb()
    shape = (H, W)

    def pixels(name, n=150, **params):
        out = sample_pattern(name, n, valid, np.random.default_rng(3), rgb, params or None)
        return out, np.column_stack([out.cols, out.rows]).astype(float)

    _, grid = pixels("grid")
    _, uniform = pixels("uniform")
    _, clustered = pixels("clustered", clusters=3, sigma_px=6.0)
    assert clark_evans(grid, shape) > 1.6  # regular
    assert 0.8 < clark_evans(uniform, shape) < 1.25  # random
    assert clark_evans(clustered, shape) < 0.6  # clustered
    lidar, _ = pixels("lidar", lines=8)
    assert len(np.unique(lidar.rows)) == 8
    counts = np.bincount(lidar.rows)[np.unique(lidar.rows)]
    assert counts.max() - counts.min() <= 1  # full rows: the points split evenly over the lines
    edges, _ = pixels("edges", min_gradient=20.0)
    assert np.all(image_gradient(rgb)[edges.rows, edges.cols] >= 20.0)


def test_sampler_inputs_are_validated():
    with pytest.raises(InputError, match="unknown sparse pattern"):
        sample_pattern("poisson", 10, np.ones((H, W), bool), np.random.default_rng(0))
    with pytest.raises(InputError, match="points"):
        sample_pattern("uniform", 0, np.ones((H, W), bool), np.random.default_rng(0))
    with pytest.raises(InputError, match="needs the RGB"):
        sample_pattern("edges", 10, np.ones((H, W), bool), np.random.default_rng(0))
    with pytest.raises(InputError, match="sigma_px"):
        sample_pattern("clustered", 10, np.ones((H, W), bool), np.random.default_rng(0), params={"sigma_px": -1})
