"""training.sources, training.cache, training.inputs: frame sources (visynth, VOID, NYUv2, TartanAir), the HDF5
precompute cache, the Dataset, and the model inputs."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import scipy.io
import torch

from visynth.base.errors import InputError
from visynth.sim.dataset.manifest import Manifest
from visynth.sim.formats.void import write_depth_png, write_validity_png
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sparse.store import read_sparse
from visynth.training.align import AlignStatus, DepthRange
from visynth.training.cache import CachedFrames, PrecomputeSpec, precompute
from visynth.training.data import DataConfig
from visynth.training.inputs import cover_size, resize_linear, resize_sparse, unit_range
from visynth.training.mono.coherent import FrameView
from visynth.training.mono.spec import MonoChoice
from visynth.training.scaffold import ScaffoldStatus
from visynth.training.sml import InputSpec
from visynth.training.sources import DatasetArg, SourceConfig, open_frames, open_source, resolve_sparse

SPARSE = "uniform_50_gt"


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    """Two tiny rendered sequences that differ (other seeds, so other rooms): train and val."""
    root = tmp_path_factory.mktemp("seqs")
    for name, seed in (("a", 0), ("b", 5)):
        generate(
            GenerateConfig(
                preset="indoor", frames=4, width=64, height=48, quality="fast", seed=seed, sparse=("uniform:50:gt",)
            ),
            root / name,
            progress=False,
        )
    return root


def spec_for(train: SourceConfig, val: SourceConfig | None = None, **data) -> PrecomputeSpec:
    config = DataConfig(train=train, val=val, train_size=(32, 64), **data)
    return PrecomputeSpec.from_config(config, (0.1, 80.0), seed=0)


def visynth(root: Path, sparse: str = SPARSE, **kw) -> SourceConfig:
    return SourceConfig(kind="visynth", root=str(root), sparse=sparse, **kw)


def moments(maps) -> tuple[float, float]:
    values = np.concatenate([np.asarray(m, np.float64).ravel() for m in maps])
    return float(values.mean()), float(values.std())


def test_cache_holds_ga_scaffold_targets_and_train_only_statistics(sequences, tmp_path):
    spec = spec_for(visynth(sequences / "a"), visynth(sequences / "b"))
    report = precompute(spec, tmp_path, progress=False)
    assert not report.reused and report.stand_in and "stand-in" in report.mono_label
    assert report.splits["train"].frames == 4 and report.splits["val"].frames == 4
    assert report.splits["train"].too_few_points == 0
    with h5py.File(report.path) as f:
        train, val = f["train"], f["val"]
        assert train["ga_inv"].shape == (4, 48, 64) and train["target_valid"].dtype == bool
        assert "rgb" not in train
        np.testing.assert_array_equal(train["n_points"][:], 50)
        # The cached sparse depth is the stored set, inverted.
        sparse, valid = read_sparse(sequences / "a", SPARSE, 2)
        np.testing.assert_array_equal(train["sparse_valid"][2], valid)
        np.testing.assert_allclose(train["sparse_inv"][2][valid], 1.0 / sparse[valid], rtol=1e-6)
        # GA depth is clamped to the prediction range; the scaffold equals the sparse / GA ratio at the knots.
        ga = train["ga_inv"][:]
        assert ga.min() >= 1 / 80.0 - 1e-7 and ga.max() <= 1 / 0.1 + 1e-6
        knots = train["sparse_valid"][1]
        np.testing.assert_allclose(train["scaffold"][1][knots], train["sparse_inv"][1][knots] / ga[1][knots], rtol=1e-5)
        stored = report.stats
        ga_mean, ga_std = moments(ga)
        sc_mean, sc_std = moments(unit_range(s) for s in train["scaffold"][:])
        val_ga_mean, _ = moments(val["ga_inv"][:])
        val_sc_mean, _ = moments(unit_range(s) for s in val["scaffold"][:])
    assert stored.ga_mean == pytest.approx(ga_mean, rel=1e-6) and stored.ga_std == pytest.approx(ga_std, rel=1e-6)
    assert stored.scaffold_mean == pytest.approx(sc_mean, rel=1e-6)
    assert stored.scaffold_std == pytest.approx(sc_std, rel=1e-6)
    # The val split is another room: its statistics differ, and none of them leaked into the stored ones.
    assert abs(val_ga_mean - ga_mean) > 1e-4 * ga_mean  # 100x the tolerance above: a leak would show
    assert abs(val_sc_mean - sc_mean) > 1e-3
    # Swapping the splits swaps the statistics.
    swapped = precompute(spec_for(visynth(sequences / "b"), visynth(sequences / "a")), tmp_path, progress=False)
    assert swapped.stats.ga_mean == pytest.approx(val_ga_mean, rel=1e-6)


def test_cache_is_reused_until_a_setting_changes_and_is_written_atomically(sequences, tmp_path):
    spec = spec_for(visynth(sequences / "a"))
    first = precompute(spec, tmp_path, progress=False)
    again = precompute(spec, tmp_path, progress=False)
    assert again.reused and again.path == first.path and again.stats == first.stats
    changed = dataclasses.replace(spec, valid_range=DepthRange(0.2, 5.0))
    assert precompute(changed, tmp_path, progress=False).path != first.path
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary leftovers


def _copy_with_sparse_set(src: Path, dst: Path, name: str, points_in_frame: dict[int, int]) -> Path:
    """Copy a sequence and add a sparse set that keeps only the first N points of the chosen frames."""
    shutil.copytree(src, dst)
    for i in range(4):
        depth, valid = read_sparse(src, SPARSE, i)
        if i in points_in_frame:
            keep = np.zeros_like(valid)
            rows, cols = np.nonzero(valid)
            keep[rows[: points_in_frame[i]], cols[: points_in_frame[i]]] = True
            depth, valid = np.where(keep, depth, 0).astype(np.float32), keep
        write_depth_png(dst / "sparse" / name / "depth" / f"{i:06d}.png", depth)
        write_validity_png(dst / "sparse" / name / "validity" / f"{i:06d}.png", valid)
    return dst


def test_frames_with_fewer_than_three_points_fall_back_to_identity_and_are_counted(sequences, tmp_path):
    seq = _copy_with_sparse_set(sequences / "a", tmp_path / "seq", "sparse2", {1: 2})
    spec = spec_for(visynth(seq, "sparse2"))
    report = precompute(spec, tmp_path / "cache", progress=False)
    split = report.splits["train"]
    assert split.too_few_points == 1 and split.ga_fallback["TOO_FEW_POINTS"] == 1
    assert split.scaffold_fallback["TOO_FEW_POINTS"] == 1
    assert any("degenerate (< 3 points, identity GA and scaffold): 1" in line for line in report.lines())
    estimator = spec.mono.build()
    sample = list(open_source(spec.splits[0][1]))[1]
    with h5py.File(report.path) as f:
        g = f["train"]
        assert (
            g["ga_status"][1] == AlignStatus.TOO_FEW_POINTS and g["scaffold_status"][1] == ScaffoldStatus.TOO_FEW_POINTS
        )
        assert (g["ga_scale"][1], g["ga_shift"][1]) == (1.0, 0.0)
        np.testing.assert_array_equal(g["scaffold"][1], 1.0)

        name = str(g["names"][1].decode())
        mono = estimator.predict(
            sample.sample.rgb,
            name=name.replace("/", "_"),
            depth=sample.sample.depth_gt_m,
            instances=sample.instances,
            # a sequence's frame: the stand-in's errors anchored to the world, as training.sources gives them
            view=FrameView(name.rpartition("/")[0], sample.time_s, sample.sample.pose, sample.sample.K),
        )
        np.testing.assert_allclose(g["ga_inv"][1], np.clip(mono, 1 / 80.0, 1 / 0.1), rtol=1e-6)
        assert all(g["ga_status"][i] == AlignStatus.OK for i in (0, 2, 3))


def test_dataset_resizes_crops_flips_and_normalises(sequences, tmp_path):
    report = precompute(spec_for(visynth(sequences / "a"), store_rgb=True), tmp_path, progress=False)
    stats = report.stats
    spec = InputSpec(("ga_depth", "scaffolding", "rgb"))
    plain = CachedFrames(report.path, "train", spec, (64, 64), augment=False)
    item = plain[3]
    assert item["x"].shape == (5, 64, 64) and item["ga_inv"].shape == (1, 64, 64)
    with h5py.File(report.path) as f:
        ga, scaffold = f["train/ga_inv"][3], f["train/scaffold"][3]
        target_valid = f["train/target_valid"][3]
    full = cover_size(ga.shape, (64, 64))
    assert full == (64, 85)  # aspect kept: 48 x 64 covers 64 x 64 at 4/3
    left = (85 - 64) // 2
    expected_ga = resize_linear(ga, full)[:, left : left + 64]
    np.testing.assert_allclose(item["ga_inv"][0].numpy(), expected_ga, rtol=1e-6)
    np.testing.assert_allclose(item["x"][0].numpy(), (expected_ga - stats.ga_mean) / stats.ga_std, rtol=1e-5, atol=1e-5)
    expected_sc = resize_linear(unit_range(scaffold), full)[:, left : left + 64]
    np.testing.assert_allclose(
        item["x"][1].numpy(), (expected_sc - stats.scaffold_mean) / stats.scaffold_std, atol=1e-5
    )
    assert item["target_valid"].sum() <= target_valid.sum() * (64 * 85) / (48 * 64) + 1
    # A flipped crop is the mirror image of the same crop, channel by channel and in its targets.
    augmented = CachedFrames(report.path, "train", spec, (64, 64), augment=True)
    augmented._window = lambda full_size: (0, left, True)
    flipped = augmented[3]
    for key in ("x", "ga_inv", "target_inv", "target_valid"):
        torch.testing.assert_close(flipped[key], torch.flip(item[key], dims=[-1]))
    torch.manual_seed(0)
    crops = {
        tuple(CachedFrames(report.path, "train", spec, (32, 32), augment=True)[0]["ga_inv"].flatten()[:3].tolist())
        for _ in range(6)
    }
    assert len(crops) > 1  # random crops differ


def test_rgb_channels_need_stored_rgb(sequences, tmp_path):
    report = precompute(spec_for(visynth(sequences / "a")), tmp_path, progress=False)
    with pytest.raises(InputError, match="store_rgb"):
        CachedFrames(report.path, "train", InputSpec(("ga_depth", "scaffolding", "grayscale")), (32, 32))


def test_sparse_points_move_to_their_pixel_never_interpolated():
    values = np.zeros((48, 64), np.float32)
    valid = np.zeros((48, 64), bool)
    values[10, 20], values[47, 63], values[0, 0] = 0.5, 0.25, 2.0
    valid[10, 20] = valid[47, 63] = valid[0, 0] = True
    out, out_valid = resize_sparse(values, valid, (96, 128))
    assert out_valid.sum() == 3
    assert out[21, 41] == 0.5 and out[95, 127] == 0.25 and out[1, 1] == 2.0  # pixel centres: (r + .5) * 2
    np.testing.assert_array_equal(np.unique(out[out_valid]), [0.25, 0.5, 2.0])


@pytest.mark.parametrize("inverse", [True, False])
def test_a_shrunk_sparse_map_keeps_every_target_pixel_and_the_nearer_point_wins(inverse):
    # 640x480 sensor -> 128x96 network (factor 5): many of 3000 random points share a target pixel.
    rng = np.random.default_rng(4)
    values = np.zeros((480, 640), np.float32)
    valid = np.zeros((480, 640), bool)
    rows, cols = rng.integers(0, 480, 3000), rng.integers(0, 640, 3000)
    values[rows, cols] = rng.uniform(0.3, 5.0, 3000).astype(np.float32)
    valid[rows, cols] = True
    out, out_valid = resize_sparse(values, valid, (96, 128), inverse=inverse)
    # Brute force: each source point's pixel centre falls in target pixel (r // 5, c // 5).
    expected = {}
    for r, c in zip(*np.nonzero(valid)):
        key, v = (r // 5, c // 5), values[r, c]
        expected[key] = v if key not in expected else (max if inverse else min)(expected[key], v)
    assert out_valid.sum() == len(expected) < valid.sum()  # collisions happened; no pixel lost, none invented
    for (r, c), v in expected.items():
        assert out_valid[r, c] and out[r, c] == v
    assert not out[~out_valid].any()


def test_an_enlarged_sparse_map_shrinks_back_to_the_same_points():
    rng = np.random.default_rng(1)
    values = np.zeros((48, 64), np.float32)
    valid = rng.random((48, 64)) < 0.1
    values[valid] = rng.uniform(0.2, 4.0, valid.sum())
    up, up_valid = resize_sparse(values, valid, (480, 640))
    assert up_valid.sum() == valid.sum()
    back, back_valid = resize_sparse(up, up_valid, (48, 64))
    np.testing.assert_array_equal(back_valid, valid)
    np.testing.assert_array_equal(back, values)


def test_a_built_dataset_is_read_by_split_and_incomplete_sequences_are_skipped(sequences, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(sequences / "a", root / "train" / "scene0" / "seq0")
    shutil.copytree(sequences / "b", root / "val" / "scene1" / "seq0")
    broken = root / "train" / "scene2" / "seq0"
    shutil.copytree(sequences / "b", broken)
    meta = (broken / "meta.json").read_text().replace('"complete"', '"rendering"')
    (broken / "meta.json").write_text(meta)
    source = open_source(visynth(root, split="train"))
    assert len(source) == 4 and any("incomplete" in note for note in source.notes)
    assert [f.sample.name for f in source][0] == "train/scene0/seq0/000000"
    assert len(open_source(visynth(root, split="val", max_frames=3))) == 3


# ------------------------------------------------------------------------------------------- real datasets


def _depth(rng, h, w):
    # A tilted plane 1 .. 4 m, quantised to 1/256 m so VOID PNGs hold it exactly.
    rows = np.linspace(0, 1, h)[:, None]
    plane = 1.0 + 3.0 * rows + 0.3 * rng.random((h, w))
    return (np.round(plane * 256) / 256).astype(np.float32)


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_void(root: Path, rng, h=24, w=32) -> None:
    lists = {k: [] for k in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")}
    seq = Path("void_150") / "data" / "room"
    (root / seq).mkdir(parents=True)
    np.savetxt(root / seq / "K.txt", np.array([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]]))
    for ts in ("100.0", "100.1"):
        gt = _depth(rng, h, w)
        valid = np.zeros((h, w), bool)
        valid.flat[rng.choice(h * w, 40, replace=False)] = True
        _write_rgb(root / seq / "image" / f"{ts}.png", rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
        write_depth_png(root / seq / "ground_truth" / f"{ts}.png", gt)
        write_depth_png(root / seq / "sparse_depth" / f"{ts}.png", np.where(valid, gt, 0))
        write_validity_png(root / seq / "validity_map" / f"{ts}.png", valid)
        for kind in ("image", "sparse_depth", "validity_map", "ground_truth"):
            lists[kind].append(f"{seq.as_posix()}/{kind}/{ts}.png")
        lists["intrinsics"].append(f"{seq.as_posix()}/K.txt")
    for kind, entries in lists.items():
        (root / "void_150" / f"train_{kind}.txt").write_text("\n".join(entries) + "\n")


def write_tartanair(root: Path, rng, n=3, h=24, w=32) -> None:
    seq = root / "office" / "Easy" / "P000"
    for i in range(n):
        _write_rgb(seq / "image_left" / f"{i:06d}_left.png", rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
        (seq / "depth_left").mkdir(parents=True, exist_ok=True)
        np.save(seq / "depth_left" / f"{i:06d}_left_depth.npy", _depth(rng, h, w))
    np.savetxt(seq / "pose_left.txt", np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1)))


def write_nyu(root: Path, rng, n=4, h=24, w=32) -> Path:
    mat = root / "nyu_depth_v2_labeled.mat"
    root.mkdir(parents=True, exist_ok=True)
    with h5py.File(mat, "w") as f:  # MATLAB v7.3 axis order as h5py sees it: (N, C, W, H) and (N, W, H)
        f["images"] = rng.integers(0, 256, (n, 3, w, h), dtype=np.uint8)
        f["depths"] = np.stack([_depth(rng, h, w).T for _ in range(n)])
    scipy.io.savemat(root / "splits.mat", {"trainNdxs": np.array([[1], [2], [4]]), "testNdxs": np.array([[3]])})
    return mat


def test_void_nyuv2_and_tartanair_frames_go_through_the_same_precompute(tmp_path):
    rng = np.random.default_rng(3)
    write_void(tmp_path / "void", rng)
    write_tartanair(tmp_path / "tartanair", rng)
    mat = write_nyu(tmp_path / "nyu", rng)
    cases = [
        (SourceConfig(kind="void", root=str(tmp_path / "void"), split="train"), 2, 40),
        (SourceConfig(kind="nyuv2", root=str(mat), split="train", sparse="uniform:30"), 3, 30),
        (SourceConfig(kind="tartanair", root=str(tmp_path / "tartanair"), sparse="uniform:25:gt"), 3, 25),
    ]
    for source, frames, points in cases:
        report = precompute(spec_for(source, valid_range=(0.2, 5.0)), tmp_path / "cache", progress=False)
        assert report.splits["train"].frames == frames, source.kind
        with h5py.File(report.path) as f:
            np.testing.assert_array_equal(f["train/n_points"][:], points)
            assert f["train/ga_inv"].shape == (frames, 24, 32)
            assert np.all(f["train/ga_status"][:] == AlignStatus.OK)
            # Ground truth 1 .. 4.3 m lies inside the valid range everywhere.
            assert f["train/target_valid"][:].all()


# ------------------------------------------------------------------------------------------- bad input


def test_nan_depth_mismatched_sizes_and_missing_files_are_input_errors(sequences, tmp_path):
    seq = tmp_path / "seq"
    shutil.copytree(sequences / "a", seq)
    depth_file = seq / "depth_left" / "000002_left_depth.npy"
    depth = np.load(depth_file)
    depth[5, 5] = np.nan
    np.save(depth_file, depth)
    with pytest.raises(InputError, match=r"000002_left_depth\.npy.*NaN"):
        list(open_source(visynth(seq)))

    seq2 = tmp_path / "seq2"
    shutil.copytree(sequences / "a", seq2)
    write_depth_png(seq2 / "sparse" / SPARSE / "depth" / "000001.png", np.zeros((24, 32), np.float32))
    with pytest.raises(InputError, match="frame 000001 is 32x24"):
        list(open_source(visynth(seq2)))

    with pytest.raises(InputError, match="no sparse set 'vins_150_gt'.*uniform_50_gt"):
        open_source(visynth(sequences / "a", "vins_150_gt"))
    with pytest.raises(InputError, match="not found"):
        open_source(visynth(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="unknown key"):
        DataConfig.from_mapping({"train": {"kind": "visynth", "root": "x", "sparse": "s", "colour": 1}}, "cfg.yaml")
    with pytest.raises(InputError, match="multiples of 32"):
        DataConfig(train=visynth(sequences / "a"), train_size=(48, 64))
    with pytest.raises(InputError, match="'sparse' is required"):
        SourceConfig(kind="nyuv2", root="x.mat", split="train")
    with pytest.raises(InputError, match="unknown monocular estimator 'dpt_huge'"):
        MonoChoice("dpt_huge")


def test_the_same_recipe_and_seed_give_the_same_points_in_training_and_in_eval(sequences, tmp_path):
    recipe = "uniform:20:gt"
    report = precompute(spec_for(visynth(sequences, recipe)), tmp_path, progress=False)
    dataset = DatasetArg.parse(f"visynth:{sequences}")
    evaluated = list(open_frames(dataset, resolve_sparse(dataset, recipe), None, None, seed=0))
    with h5py.File(report.path) as f:
        train = f["train"]
        assert [n.decode() for n in train["names"][:]] == [frame.sample.name for frame in evaluated]
        for k, frame in enumerate(evaluated):
            assert frame.sample.sparse_valid.sum() == 20
            np.testing.assert_array_equal(train["sparse_valid"][k], frame.sample.sparse_valid)
            valid = frame.sample.sparse_valid
            expected = 1.0 / frame.sample.sparse_depth_m[valid]
            np.testing.assert_allclose(train["sparse_inv"][k][valid], expected, rtol=1e-6)
    # A built dataset (DIR with manifest.json) names and seeds its sequences from DIR: training on DIR with
    # split train and evaluating DIR/train draw the same points.
    built = tmp_path / "built"
    (built / "train").mkdir(parents=True)
    Manifest({}, "x", {"train": []}).save(built)  # (keep_every unset: every frame)
    for seq in sorted(p for p in sequences.iterdir() if p.is_dir()):
        shutil.copytree(seq, built / "train" / seq.name)
    sparse = resolve_sparse(dataset, recipe)
    from_split = list(open_frames(DatasetArg.parse(f"visynth:{built}"), sparse, "train", None, seed=0))
    from_folder = list(open_frames(DatasetArg.parse(f"visynth:{built / 'train'}"), sparse, None, None, seed=0))
    assert [f.sample.name for f in from_split] == [f.sample.name for f in from_folder]
    assert all(np.array_equal(a.sample.sparse_valid, b.sample.sparse_valid) for a, b in zip(from_split, from_folder))
    # The points are the seed's: another seed moves them, and a recipe is not the stored set of the same name.
    reseeded = list(open_frames(dataset, resolve_sparse(dataset, recipe), None, None, seed=1))
    assert all(not np.array_equal(a.sample.sparse_valid, b.sample.sparse_valid) for a, b in zip(evaluated, reseeded))
