"""Training for robustness (issue 28 §3): a weighted list of training sparse sources, point dropout, depth noise and
outliers; the checkpoint records them and `visynth eval` says them (CPU, tiny inputs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from tests.helpers import generated
from visynth.base.errors import InputError
from visynth.training.cache import CachedFrames, CachedPairs, PrecomputeSpec, precompute
from visynth.training.data import DataConfig, RobustConfig
from visynth.training.inputs import SmlPredictor
from visynth.training.sml import InputSpec, read_checkpoint

SPEC = InputSpec(("ga_depth", "scaffolding"))


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    return generated(tmp_path_factory.mktemp("seq") / "seq", frames=4, width=64, height=48, sparse=("uniform:50:gt",))


def data_mapping(sequence: Path, work: Path, **extra) -> dict:
    return {
        "train": {
            "kind": "visynth",
            "root": str(sequence),
            "sparse": [{"source": "uniform_50_gt", "weight": 3}, {"source": "uniform:12:gt", "weight": 1}],
        },
        "mono": {"name": "simulated"},
        "cache_dir": str(work / "cache"),
        "train_size": [32, 64],
        "batch_size": 2,
        "num_workers": 0,
        **extra,
    }


# ------------------------------------------------------------------------------------------- the settings


def test_a_list_of_sparse_sources_becomes_one_training_split_each(sequence, tmp_path):
    data = DataConfig.from_mapping(data_mapping(sequence, tmp_path), "cfg.yaml")
    sources = data.train_sources()
    assert [(name, source.sparse, weight) for name, source, weight in sources] == [
        ("train", "uniform_50_gt", 3.0),
        ("train.1", "uniform:12:gt", 1.0),
    ]
    assert [name for name, _ in data.splits()] == ["train", "train.1"]
    assert data.sparse_record() == [
        {"source": "uniform_50_gt", "weight": 0.75},
        {"source": "uniform:12:gt", "weight": 0.25},
    ]
    # A plain string is one source, weight 1; the config without a list is unchanged.
    single = data_mapping(sequence, tmp_path)
    single["train"]["sparse"] = "uniform_50_gt"
    assert DataConfig.from_mapping(single, "cfg.yaml").train_sources()[0][1].sparse == "uniform_50_gt"


@pytest.mark.parametrize(
    "sparse, message",
    [
        ([], "non-empty list"),
        (["uniform_50_gt", "uniform_50_gt"], "listed twice"),
        ([{"source": "uniform_50_gt", "weight": 0}], "weight must be a number > 0"),
        ([{"source": "uniform_50_gt", "wieght": 1}], "unknown key"),
    ],
)
def test_bad_source_lists_are_one_message(sequence, tmp_path, sparse, message):
    mapping = data_mapping(sequence, tmp_path)
    mapping["train"]["sparse"] = sparse
    with pytest.raises(InputError, match=message):
        DataConfig.from_mapping(mapping, "cfg.yaml")


@pytest.mark.parametrize(
    "robust, message",
    [
        ({"keep": [0.0, 1.0]}, r"keep\[0\]"),
        ({"keep": [0.9, 0.3]}, "min <= max"),
        ({"noise": -0.1}, "relative sd"),
        ({"outliers": 1.5}, "outliers"),
        ({"outlier_range": [1.2, 2.0]}, "low < 1 < high"),
    ],
)
def test_bad_robustness_options_are_one_message(sequence, tmp_path, robust, message):
    with pytest.raises(InputError, match=message):
        DataConfig.from_mapping(data_mapping(sequence, tmp_path, robust=robust), "cfg.yaml")


@pytest.mark.parametrize(
    "extra, message",
    [
        ({"mono_draws": 0}, "data.mono_draws: expected a positive integer"),
        ({"mono_draws": True}, "data.mono_draws: expected a positive integer"),
        ({"mono_draws": "3"}, "data.mono_draws: expected a positive integer"),
        ({"mono_draws": 2, "mono": {"name": "precomputed", "options": {"folder": "."}}}, "need the stand-in"),
    ],
)
def test_bad_mono_draws_are_one_message(sequence, tmp_path, extra, message):
    with pytest.raises(InputError, match=message):
        DataConfig.from_mapping(data_mapping(sequence, tmp_path, **extra), "cfg.yaml")


@pytest.mark.parametrize(
    "value, message",
    [
        ([0.0, 2.0], r"data.scene_scale: expected \[low, high\] with 0 < low <= 1 <= high, got \[0.0, 2.0\]"),
        ([1.2, 2.0], r"0 < low <= 1 <= high, got \[1.2, 2.0\]"),
        ([0.5, 0.9], r"0 < low <= 1 <= high, got \[0.5, 0.9\]"),
        ("x", r"data.scene_scale: expected two numbers \[a, b\], got 'x'"),
    ],
)
def test_a_bad_scene_scale_is_one_message(sequence, tmp_path, value, message):
    with pytest.raises(InputError, match=message):
        DataConfig.from_mapping(data_mapping(sequence, tmp_path, scene_scale=value), "cfg.yaml")


def test_a_scaled_scene_divides_every_inverse_depth_and_keeps_the_scaffolding(sequence, tmp_path):
    data = DataConfig.from_mapping(data_mapping(sequence, tmp_path, scene_scale=[0.5, 2.0]), "cfg.yaml")
    report = precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), seed=0), tmp_path / "cache", progress=False)
    plain = CachedFrames(report.path, "train", SPEC, (32, 64))
    scaled = CachedFrames(report.path, "train", SPEC, (32, 64), scene_scale=data.scene_scale)
    # Off, nothing is drawn: the runs without the option keep their random streams, and so their numbers.
    state = torch.random.get_rng_state()
    assert plain._draw_scale() == 1.0 and torch.equal(torch.random.get_rng_state(), state)
    draws = np.array([scaled._draw_scale() for _ in range(4000)])
    assert draws.min() >= 0.5 and draws.max() <= 2.0
    # log-uniform on [ln 0.5, ln 2]: mean 0, sd ln(4) / sqrt(12) (4 s.e. of 4000 draws)
    assert abs(np.log(draws).mean()) < 4 * 0.4 / np.sqrt(4000)
    assert np.log(draws).std() == pytest.approx(np.log(4) / np.sqrt(12), rel=0.05)
    scaled._draw_scale = lambda: 1.6

    def sample(frames):  # the same draw of the mix's source for both
        torch.manual_seed(3)
        return frames[2]

    a, b = sample(plain), sample(scaled)
    torch.testing.assert_close(b["ga_inv"], a["ga_inv"] / 1.6)
    torch.testing.assert_close(b["target_inv"], a["target_inv"] / 1.6)
    torch.testing.assert_close(b["scaffold"], a["scaffold"])
    assert torch.equal(b["target_valid"], a["target_valid"])
    # The network's GA channel is the normalised GA inverse depth: it moves, the scaffolding's does not.
    ga_mean, ga_std = plain.stats.ga_mean, plain.stats.ga_std
    torch.testing.assert_close(b["x"][0], ((a["x"][0] * ga_std + ga_mean) / 1.6 - ga_mean) / ga_std)
    torch.testing.assert_close(b["x"][1], a["x"][1])


def test_a_scaled_frame_pair_scales_its_translation_with_its_depths(sequence, tmp_path):
    data = DataConfig.from_mapping(data_mapping(sequence, tmp_path), "cfg.yaml")
    report = precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), seed=0), tmp_path / "cache", progress=False)
    plain = CachedPairs(report.path, "train", SPEC, (32, 64))
    scaled = CachedPairs(report.path, "train", SPEC, (32, 64), scene_scale=(0.5, 2.0))
    scaled._draw_scale = lambda: 0.7
    torch.manual_seed(0)
    a = plain[0]
    torch.manual_seed(0)
    b = scaled[0]
    assert float(b["warp_t_z"]) == pytest.approx(0.7 * float(a["warp_t_z"]))
    torch.testing.assert_close(b["next"]["target_inv"], a["next"]["target_inv"] / 0.7)
    for name in ("warp_u", "warp_v", "warp_ray_z", "warp_valid"):
        assert torch.equal(b[name], a[name])
    # z'(p) = d_a(p) ray_z(p) + t_z: the scaled scene carries every depth to 0.7 x the plain one's.
    valid = a["warp_valid"] & a["target_valid"]
    carried = lambda s: 1 / s["target_inv"][valid] * s["warp_ray_z"][valid] + s["warp_t_z"]  # noqa: E731
    torch.testing.assert_close(carried(b), 0.7 * carried(a))


# ------------------------------------------------------------------------------------------- the perturbation


def _points(n: int, shape=(120, 160), seed=0):
    rng = np.random.default_rng(seed)
    depth = np.zeros(shape, np.float32)
    valid = np.zeros(shape, bool)
    flat = rng.choice(shape[0] * shape[1], n, replace=False)
    depth.flat[flat] = rng.uniform(0.5, 5.0, n)
    valid.flat[flat] = True
    return depth, valid


def test_the_default_changes_nothing():
    depth, valid = _points(200)
    robust = RobustConfig()
    assert not robust.active and robust.describe() == "none"
    out, out_valid = robust.perturb(depth, valid, np.random.default_rng(0))
    np.testing.assert_array_equal(out_valid, valid)
    np.testing.assert_array_equal(out, depth)


def test_dropout_keeps_a_fraction_in_range_and_moves_no_point():
    depth, valid = _points(1000)
    robust = RobustConfig(keep=(0.3, 1.0))
    rng = np.random.default_rng(1)
    kept = []
    for _ in range(200):
        out, out_valid = robust.perturb(depth, valid, rng)
        assert not (out_valid & ~valid).any()  # no point invented or moved
        np.testing.assert_array_equal(out[out_valid], depth[out_valid])  # kept points keep their depth
        assert not out[~out_valid].any()
        kept.append(out_valid.sum() / 1000)
    assert 0.3 <= min(kept) < 0.35 and 0.95 < max(kept) <= 1.0  # uniform over 30-100 %
    assert np.mean(kept) == pytest.approx(0.65, abs=0.03)


def test_noise_is_multiplicative_with_the_given_sd():
    depth, valid = _points(4000)
    out, out_valid = RobustConfig(noise=0.05).perturb(depth, valid, np.random.default_rng(2))
    np.testing.assert_array_equal(out_valid, valid)
    log_ratio = np.log(out[valid] / depth[valid])
    assert np.std(log_ratio) == pytest.approx(0.05, rel=0.05) and abs(np.mean(log_ratio)) < 0.005


def test_outliers_hit_the_given_fraction_within_the_factor_range():
    depth, valid = _points(4000)
    out, _ = RobustConfig(outliers=0.1, outlier_range=(0.5, 2.0)).perturb(depth, valid, np.random.default_rng(0))
    ratio = out[valid] / depth[valid]
    moved = ~np.isclose(ratio, 1.0)
    assert moved.mean() == pytest.approx(0.1, abs=0.02)  # 4 sd of a binomial share over 4000
    assert ratio.min() >= 0.5 - 1e-6 and ratio.max() <= 2.0 + 1e-6
    assert (ratio[moved] < 1).mean() == pytest.approx(0.5, abs=0.1)  # below and above 1 alike


# ------------------------------------------------------------------------------------------- cache and training


def test_each_sample_draws_a_source_by_weight_and_robust_refits_ga(sequence, tmp_path):
    data = DataConfig.from_mapping(data_mapping(sequence, tmp_path, robust={"keep": [0.3, 0.3]}), "cfg.yaml")
    report = precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), seed=0), tmp_path / "cache", progress=False)
    assert set(report.splits) == {"train", "train.1"}
    mix = tuple((name, weight) for name, _, weight in data.train_sources())
    torch.manual_seed(0)
    plain = CachedFrames(report.path, "train", SPEC, (32, 64), mix=mix)
    drawn = [plain[k % 4] for k in range(400)]
    share = np.mean([d["source"] == 0 for d in drawn])
    assert share == pytest.approx(0.75, abs=0.07)
    # Without perturbation each source gives its own cached point count (50 and 12 requested).
    counts = {s: {d["points"] for d in drawn if d["source"] == s} for s in (0, 1)}
    assert max(counts[1]) <= 12 < min(counts[0])
    robust = CachedFrames(report.path, "train", SPEC, (32, 64), robust=data.robust)
    for k in range(4):
        full = plain._group()["train"]["sparse_valid"][k].sum()
        sample = robust[k]
        assert sample["points"] == max(1, round(0.3 * full))  # keep exactly 30 %: GA refitted on those
        assert not torch.equal(sample["ga_inv"], plain[k]["ga_inv"]) or full < 4


def test_the_mix_runs_the_monocular_estimator_once_per_frame(sequence, tmp_path, monkeypatch):
    from visynth.training import cache
    from visynth.training.mono.simulated import SimulatedEstimator

    calls = []
    predict = SimulatedEstimator.predict
    monkeypatch.setattr(SimulatedEstimator, "predict", lambda self, *a, **k: calls.append(1) or predict(self, *a, **k))
    data = DataConfig.from_mapping(data_mapping(sequence, tmp_path), "cfg.yaml")
    spec = PrecomputeSpec.from_config(data, (0.1, 80.0), seed=0)
    shared = precompute(spec, tmp_path / "shared", progress=False)
    assert len(calls) == 4  # 4 frames, 2 sources: the second source reads the first's maps
    # Past the memory bound every split runs the estimator itself, and writes the same cache.
    monkeypatch.setattr(cache, "MAX_HELD_BYTES", 0)
    calls.clear()
    alone = precompute(spec, tmp_path / "alone", progress=False)
    assert len(calls) == 8
    groups = [CachedFrames(r.path, "train", SPEC, (32, 64))._group() for r in (shared, alone)]
    for split in ("train", "train.1"):
        for name in ("ga_inv", "scaffold", "ga_scale", "ga_shift", "n_points"):
            np.testing.assert_array_equal(groups[0][split][name][:], groups[1][split][name][:])
    assert not np.array_equal(groups[0]["train"]["ga_inv"][:], groups[0]["train.1"]["ga_inv"][:])


def _stand_in_cache(sequence, work, **extra):
    data = DataConfig.from_mapping(data_mapping(sequence, work, **extra), "cfg.yaml")
    return data, precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), seed=0), work / "cache", progress=False)


def test_the_stand_in_drawn_n_times_is_n_seeds_and_each_sample_refits_on_one(sequence, tmp_path):
    data, report = _stand_in_cache(sequence, tmp_path, mono_draws=3)
    # Draw k is the stand-in seeded k (the config's seed 0 plus k): the one-draw cache of that seed holds it.
    singles = [
        _stand_in_cache(
            sequence,
            tmp_path / f"seed{k}",
            mono={"name": "simulated", "options": {"seed": k}},
            robust={"keep": [0.5, 0.5]},
        )[1]
        for k in range(3)
    ]
    assert report.path != singles[0].path  # the draws are in the cache's name
    group = CachedFrames(report.path, "train", SPEC, (32, 64))._group()
    for split in ("train", "train.1"):
        draws = [group[split][name][:] for name in ("mono_inv", "mono_inv.1", "mono_inv.2")]
        for k, single in enumerate(singles):
            np.testing.assert_array_equal(
                draws[k], CachedFrames(single.path, "train", SPEC, (32, 64))._group()[split]["mono_inv"][:]
            )
        assert not np.allclose(draws[0], draws[1]) and not np.allclose(draws[1], draws[2])
    # Each sample reads one draw, uniformly, and fits GA on it: a frame's samples show exactly the 3 draws' GA.
    frames = CachedFrames(report.path, "train", SPEC, (32, 64), mono_draws=3)
    by_draw = []
    for k in range(3):
        frames._draw_mono = lambda k=k: k
        by_draw.append(frames[0]["ga_inv"])
    del frames._draw_mono
    assert not torch.equal(by_draw[0], by_draw[1]) and not torch.equal(by_draw[1], by_draw[2])
    torch.manual_seed(0)
    samples = [frames[0]["ga_inv"] for _ in range(300)]
    seen = [next(k for k, ga in enumerate(by_draw) if torch.equal(s, ga)) for s in samples]
    assert np.bincount(seen, minlength=3) == pytest.approx([100, 100, 100], abs=25)
    # Asking for more draws than the cache holds is one message.
    with pytest.raises(InputError, match="data.mono_draws 4 needs the monocular maps"):
        CachedFrames(report.path, "train", SPEC, (32, 64), mono_draws=4)


def test_a_frame_pair_reads_one_draw_for_both_frames(sequence, tmp_path):
    _, report = _stand_in_cache(sequence, tmp_path, mono_draws=3)
    frames = CachedFrames(report.path, "train", SPEC, (32, 64), mono_draws=3)
    pairs = CachedPairs(report.path, "train", SPEC, (32, 64), mono_draws=3)
    ga = {}
    for k in range(3):
        frames._draw_mono = lambda k=k: k
        ga[k] = [frames[i]["ga_inv"] for i in range(2)]
    torch.manual_seed(0)
    for _ in range(20):
        pair = pairs[0]
        draw_a = next(k for k in range(3) if torch.equal(pair["ga_inv"], ga[k][0]))
        assert torch.equal(pair["next"]["ga_inv"], ga[draw_a][1])


def test_the_checkpoint_records_the_sources_and_options_and_eval_says_them(sequence, tmp_path):
    # Imported here: the trainer brings Lightning (about 3 s of CPU), which only this (slow) test needs and every
    # xdist worker would otherwise pay at collection.
    from visynth.training.trainer import load_config, run_training

    robust = {"keep": [0.3, 1.0], "noise": 0.02, "outliers": 0.05}
    config = {
        "seed": 0,
        "data": {
            **data_mapping(sequence, tmp_path, robust=robust, mono_draws=2, scene_scale=[0.5, 2.0]),
            "augment": False,
        },
        "model": {"depth_range": [0.1, 80.0]},
        "checkpoint": {"every_n_epochs": None, "every_n_train_steps": 4},
        "trainer": {
            "out_dir": str(tmp_path / "run"),
            "max_steps": 4,
            "max_epochs": -1,
            "accelerator": "cpu",
            "devices": 1,
            "progress_bar": False,
            "num_sanity_val_steps": 0,
        },
    }
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(config))
    result = run_training(load_config(path))
    data = read_checkpoint(result.checkpoints[0])["hyper_parameters"]["data"]
    assert data["train_sparse"] == [
        {"source": "uniform_50_gt", "weight": 0.75},
        {"source": "uniform:12:gt", "weight": 0.25},
    ]
    assert data["robust"] == {"keep": [0.3, 1.0], "noise": 0.02, "outliers": 0.05, "outlier_range": [0.5, 2.0]}
    assert data["mono_draws"] == 2
    assert data["scene_scale"] == [0.5, 2.0]
    note = SmlPredictor(result.checkpoints[0]).training_note()
    assert note == (
        "SML trained on sparse uniform_50_gt (75%), uniform:12:gt (25%); robustness: keep 30%-100% of the "
        "points, depth noise 2.0%, 5.0% outliers x0.5..x2; 2 draws of the stand-in; scenes scaled x0.5..x2; "
        "scales multiply GA (VI-Depth's head)"
    )
