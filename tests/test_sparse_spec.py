"""sim.sparse.spec (the recipe grammar and shared defaults), the sparse registries, and a set's summary figures."""

import subprocess
import sys

import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.eval.run import resolve_sparse
from visynth.sim.sparse.depth import DEPTH_SOURCES
from visynth.sim.sparse.patterns import SAMPLERS
from visynth.sim.sparse.sparsify import SparsifySpec, is_recipe
from visynth.sim.sparse.spec import DEFAULT_POINTS, MIN_VALID_POINTS, VALID_RANGE_M, parse_spec
from visynth.sim.sparse.stats import FrameStats, error_by_depth, frame_stats, summarise
from visynth.sim.sparse.trackers import TRACKERS, make_tracker
from visynth.training import align
from visynth.training.sources import DatasetArg, sparse_spec


def test_the_grammar_and_its_defaults():
    assert parse_spec("xivo:1500:vio") == ("xivo_1500_vio", "xivo", 1500, "vio")
    assert parse_spec("uniform:50") == ("uniform_50_gt", "uniform", 50, "gt")
    assert parse_spec("vins:150:gt:mine").name == "mine"
    assert parse_spec("vio:150") == ("vio_150", "vins", 150, "vio")
    for bad in ("vins", "vins:many", "vins:1:gt:a:b", ":150", "vio:1:2:3"):
        with pytest.raises(InputError, match="--sparse"):
            parse_spec(bad)
    assert is_recipe("xivo:500:vio") and is_recipe("vio:150")
    assert not is_recipe("xivo_500_vio") and not is_recipe("harris_kmeans:1500") and not is_recipe(None)
    assert SparsifySpec().points == DEFAULT_POINTS == 150
    assert VALID_RANGE_M == (0.2, 5.0) and MIN_VALID_POINTS == 3


def test_training_and_evaluation_read_recipes_through_the_one_parser():
    spec = sparse_spec("xivo:500:triangulated", "tartanair")
    assert (spec.pattern, spec.points, spec.source) == ("xivo", 500, "triangulated")
    with pytest.raises(InputError, match="unknown sparse pattern 'orb'"):
        SparsifySpec.parse("orb:150")
    choice = resolve_sparse(DatasetArg("tartanair", "."), "vins:80:gt")
    assert (choice.points, choice.sparsifier) == (80, "vins")
    # training's alignment uses the same valid range and minimum as the sparse statistics
    assert (align.VOID_VALID_RANGE.min_depth, align.VOID_VALID_RANGE.max_depth) == VALID_RANGE_M
    assert align.MIN_POINTS == MIN_VALID_POINTS


def test_the_tables_are_registries_with_one_unknown_name_message():
    for table in (TRACKERS, SAMPLERS, DEPTH_SOURCES):
        assert isinstance(table, Registry)
    with pytest.raises(InputError, match=r"^unknown tracker 'orb'; expected one of vins, xivo, truth$"):
        make_tracker("orb")
    with pytest.raises(
        InputError, match=r"^unknown sparse pattern 'blue'; expected one of vins, xivo, truth, uniform, grid"
    ):
        SparsifySpec("blue")
    with pytest.raises(InputError, match=r"^unknown depth source 'sonar'; expected one of gt, triangulated"):
        SparsifySpec("vins", 150, "sonar")
    assert TRACKERS.get("xivo").Params().max_features == DEFAULT_POINTS


def test_sim_does_not_import_the_vio_which_registers_its_own_source():
    code = (
        "import sys\n"
        "from visynth.sim.sparse.depth import DEPTH_SOURCES\n"
        "import visynth.sim.sparse, visynth.sim.sparse.store\n"
        "from visynth.sim.generate import GenerateConfig\n"
        "def vio_imported(): return any(m.startswith('visynth.vio') for m in sys.modules)\n"
        "assert not vio_imported(), 'sim imported the vio'\n"
        # the VIO's entry point (pyproject.toml) names it in any process, without importing it ...
        "assert 'vio' in DEPTH_SOURCES and not vio_imported()\n"
        "GenerateConfig(imu='d435i', sparse=('xivo:150:vio',))\n"
        # ... until it is used
        "from visynth.vio.params import VioParams\n"
        "assert DEPTH_SOURCES.get('vio').params is VioParams\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_frame_stats_count_points_in_the_valid_range():
    pixels = np.array([[10.0, 10.0], [100.0, 20.0], [50.0, 90.0], [60.0, 60.0]])
    s = frame_stats(pixels, np.array([0.1, 0.5, 4.9, 7.0]), (100, 120))
    assert s.points == 4 and s.valid_points == 2


def stats(points, valid, coverage, ce):
    return FrameStats(points, valid, coverage, 1.0, ce, float("nan"), float("nan"), (), ())


def test_a_summary_counts_the_warm_up_apart_and_bins_the_error_by_true_depth():
    frames = [stats(0, 0, 0.0, float("nan")), stats(2, 2, 0.0, 0.5)]  # the warm-up
    frames += [stats(10, 9, 0.5, 1.0), stats(1, 1, 0.0, float("nan")), stats(20, 20, 0.7, 2.0), stats(30, 3, 0.9, 3.0)]
    truth = np.array([0.5, 0.5, 1.5, 1.5, 1.5, 3.0, 0.0])  # the last has no ground truth
    estimate = truth * np.array([1.1, 1.1, 1.2, 1.2, 1.2, 0.5, 1.0])
    s = summarise(frames, estimate, truth)
    assert s["frames"] == 6 and s["points_per_frame"]["median"] == 6.0
    u = s["frames_under_min_valid_points"]
    assert (u["frames"], u["warmup_frames"], u["after_warmup"]) == (3, 2, 1)
    assert s["coverage_median"] == pytest.approx(0.25) and s["clark_evans_median"] == pytest.approx(1.5)
    e = s["depth_error"]
    assert e["points"] == 6 and e["rel_median"] == pytest.approx(0.2)
    assert [(b["from_m"], b["to_m"], b["points"]) for b in e["by_depth"]] == [(0, 1, 2), (1, 2, 3), (2, 4, 1)]
    assert [b["rel_median"] for b in e["by_depth"]] == pytest.approx([0.1, 0.2, 0.5])
    assert error_by_depth(np.zeros(0), np.zeros(0)) == {
        "points": 0,
        "rel_median": None,
        "rel_p90": None,
        "by_depth": [],
    }
