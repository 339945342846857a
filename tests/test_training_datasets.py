"""Loaders for VOID, NYUv2 and TartanAir on tiny files written here in exactly the datasets' formats, and the
sparse protocols for NYUv2."""

from __future__ import annotations

import pickle
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import scipy.io

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.sim.formats.void import write_depth_png, write_validity_png
from visynth.training.datasets import DepthSample
from visynth.training.datasets.nyuv2 import NYU_K, NyuV2Dataset
from visynth.training.datasets.sparse_protocols import (
    HarrisKMeans,
    UniformRandom,
    _snap_to_distinct,
    parse_sparse_protocol,
)
from visynth.training.datasets.tartanair import TARTANAIR_K, TartanAirDataset, find_sequences
from visynth.training.datasets.void import VoidDataset

RNG_SEED = 7


def write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def random_rgb(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    return rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def quantised_depth(rng: np.random.Generator, h: int, w: int, invalid_fraction: float = 0.2) -> np.ndarray:
    # Multiples of 1/256 m survive VOID's PNG encoding exactly, so loads can be compared with ==.
    depth = rng.integers(26, 5 * 256, size=(h, w)).astype(np.float32) / np.float32(256.0)
    depth[rng.random((h, w)) < invalid_fraction] = 0.0
    return depth


# ---------------------------------------------------------------------------------------------------- VOID


H_VOID, W_VOID = 24, 32


def write_void_release(root: Path, with_pose_list: bool = True) -> dict:
    """A VOID-150 release with two sequences; returns what was written, keyed by '<seq>/<ts>'."""
    rng = np.random.default_rng(RNG_SEED)
    written, lists = (
        {},
        {
            split: {
                k: [] for k in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose")
            }
            for split in ("train", "test")
        },
    )
    for seq, split in (("birthplace_of_internet", "train"), ("classroom6", "test")):
        seq_rel = Path("void_150") / "data" / seq
        K = np.array([[514.6, 0.0, 15.3], [0.0, 515.1, 11.7], [0.0, 0.0, 1.0]])
        (root / seq_rel).mkdir(parents=True)
        np.savetxt(root / seq_rel / "K.txt", K)
        for ts in ("1552097915.8060", "1552097916.0063"):
            rgb = random_rgb(rng, H_VOID, W_VOID)
            gt = quantised_depth(rng, H_VOID, W_VOID)
            valid = rng.random((H_VOID, W_VOID)) < 0.1
            sparse = np.where(valid, gt, 0).astype(np.float32)
            pose = np.hstack([np.eye(3), rng.normal(size=(3, 1))])  # VOID writes 3x4 camera-to-world
            write_rgb(root / seq_rel / "image" / f"{ts}.png", rgb)
            write_depth_png(root / seq_rel / "ground_truth" / f"{ts}.png", gt)
            write_depth_png(root / seq_rel / "sparse_depth" / f"{ts}.png", sparse)
            write_validity_png(root / seq_rel / "validity_map" / f"{ts}.png", valid)
            (root / seq_rel / "absolute_pose").mkdir(exist_ok=True)
            np.savetxt(root / seq_rel / "absolute_pose" / f"{ts}.txt", pose)
            for kind, folder in (
                ("image", "image"),
                ("sparse_depth", "sparse_depth"),
                ("validity_map", "validity_map"),
                ("ground_truth", "ground_truth"),
            ):
                lists[split][kind].append(f"{seq_rel.as_posix()}/{folder}/{ts}.png")
            lists[split]["intrinsics"].append(f"{seq_rel.as_posix()}/K.txt")
            lists[split]["absolute_pose"].append(f"{seq_rel.as_posix()}/absolute_pose/{ts}.txt")
            written[f"{seq}/{ts}"] = dict(rgb=rgb, gt=gt, sparse=sparse, valid=valid, K=K, pose=pose)
    for split, kinds in lists.items():
        for kind, entries in kinds.items():
            if kind == "absolute_pose" and not with_pose_list:
                continue
            (root / "void_150" / f"{split}_{kind}.txt").write_text("\n".join(entries) + "\n")
    return written


@pytest.mark.parametrize("with_pose_list", [True, False])
def test_void_round_trip(tmp_path, with_pose_list):
    written = write_void_release(tmp_path, with_pose_list)
    for split, seq in (("train", "birthplace_of_internet"), ("test", "classroom6")):
        dataset = VoidDataset(tmp_path, density=150, split=split)
        assert len(dataset) == 2
        for sample in dataset:
            assert sample.name.startswith(seq + "/")
            expected = written[sample.name]
            np.testing.assert_array_equal(sample.rgb, expected["rgb"])  # channel order: RGB, not BGR
            np.testing.assert_array_equal(sample.depth_gt_m, expected["gt"])
            np.testing.assert_array_equal(sample.sparse_depth_m, expected["sparse"])
            np.testing.assert_array_equal(sample.sparse_valid, expected["valid"])
            assert sample.depth_gt_m.dtype == np.float32 and sample.sparse_valid.dtype == np.bool_
            np.testing.assert_allclose(sample.K, expected["K"], rtol=0, atol=1e-12)
            np.testing.assert_allclose(sample.pose[:3], expected["pose"], rtol=0, atol=1e-12)
            np.testing.assert_array_equal(sample.pose[3], [0, 0, 0, 1])


def test_void_list_files_must_agree(tmp_path):
    write_void_release(tmp_path)
    list_path = tmp_path / "void_150" / "test_ground_truth.txt"
    list_path.write_text(list_path.read_text().splitlines()[0] + "\n")
    with pytest.raises(InputError, match="same number of frames"):
        VoidDataset(tmp_path, 150, "test")


def test_void_missing_files_are_named(tmp_path):
    write_void_release(tmp_path)
    with pytest.raises(InputError, match="test_validity_map.txt"):
        (tmp_path / "void_150" / "test_validity_map.txt").unlink()
        VoidDataset(tmp_path, 150, "test")
    dataset = VoidDataset(tmp_path, 150, "train")
    missing = dataset.frames[1].ground_truth
    missing.unlink()
    with pytest.raises(InputError, match=str(missing)):
        dataset[1]
    with pytest.raises(InputError, match="density"):
        VoidDataset(tmp_path, 200, "test")


def test_void_size_mismatch_is_refused(tmp_path):
    write_void_release(tmp_path)
    dataset = VoidDataset(tmp_path, 150, "train")
    write_depth_png(dataset.frames[0].ground_truth, np.ones((H_VOID, W_VOID + 1), np.float32))
    with pytest.raises(InputError, match="differs from its image"):
        dataset[0]


# ---------------------------------------------------------------------------------------------------- NYUv2


def write_nyu_mat(path: Path, rgb: np.ndarray, depth: np.ndarray) -> None:
    """The labeled .mat as MATLAB v7.3 writes it: HDF5 behind a 512-byte header, axes reversed.

    MATLAB's images are H x W x 3 x N, depths H x W x N (column-major); h5py shows (N, 3, W, H) and (N, W, H).
    """
    with h5py.File(path, "w", userblock_size=512) as mat:
        mat.create_dataset("images", data=rgb.transpose(0, 3, 2, 1))  # (N, H, W, 3) -> (N, 3, W, H)
        mat.create_dataset("depths", data=depth.transpose(0, 2, 1))  # (N, H, W) -> (N, W, H)
    with open(path, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 .".ljust(128))


def nyu_frames(n: int, h: int, w: int, seed: int = RNG_SEED):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(n, h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 9.9, size=(n, h, w)).astype(np.float32)
    return rgb, depth


def test_nyu_round_trip_small(tmp_path):
    rgb, depth = nyu_frames(4, 48, 64)
    write_nyu_mat(tmp_path / "nyu_depth_v2_labeled.mat", rgb, depth)
    # Column vectors of MATLAB doubles, 1-based, as in the official splits.mat.
    scipy.io.savemat(
        tmp_path / "splits.mat", {"trainNdxs": np.array([[1.0], [3.0]]), "testNdxs": np.array([[2.0], [4.0]])}
    )
    test = NyuV2Dataset(tmp_path / "nyu_depth_v2_labeled.mat", split="test")
    train = NyuV2Dataset(tmp_path / "nyu_depth_v2_labeled.mat", split="train", splits_path=tmp_path / "splits.mat")
    assert len(test) == 2 and len(train) == 2
    for dataset, frames in ((test, (1, 3)), (train, (0, 2))):  # 1-based 2, 4 -> rows 1, 3
        for item, frame in enumerate(frames):
            sample = dataset[item]
            assert sample.rgb.shape == (48, 64, 3) and sample.depth_gt_m.shape == (48, 64)
            np.testing.assert_array_equal(sample.rgb, rgb[frame])
            np.testing.assert_array_equal(sample.depth_gt_m, depth[frame])
            assert sample.name == f"nyuv2/{frame + 1:04d}" and dataset.frame_number(item) == frame + 1
            assert sample.sparse_depth_m is None
    np.testing.assert_allclose(test[0].K, [[518.8579, 0, 325.5824], [0, 519.4696, 253.7362], [0, 0, 1]], atol=1e-4)
    everything = NyuV2Dataset(tmp_path / "nyu_depth_v2_labeled.mat", split="all")
    np.testing.assert_array_equal(everything[3].rgb, rgb[3])


def test_nyu_round_trip_real_shape(tmp_path):
    rgb, depth = nyu_frames(2, 480, 640)
    write_nyu_mat(tmp_path / "labeled.mat", rgb, depth)
    with h5py.File(tmp_path / "labeled.mat", "r") as mat:  # the shapes the real file has
        assert mat["images"].shape == (2, 3, 640, 480) and mat["depths"].shape == (2, 640, 480)
    dataset = NyuV2Dataset(tmp_path / "labeled.mat", split="all")
    sample = dataset[1]
    assert sample.rgb.shape == (480, 640, 3) and sample.rgb.flags.c_contiguous
    np.testing.assert_array_equal(sample.rgb, rgb[1])
    np.testing.assert_array_equal(sample.depth_gt_m, depth[1])
    dataset.close()


def test_nyu_dataset_survives_pickling(tmp_path):
    rgb, depth = nyu_frames(3, 12, 16)
    write_nyu_mat(tmp_path / "labeled.mat", rgb, depth)
    dataset = NyuV2Dataset(tmp_path / "labeled.mat", split="all")
    dataset[0]  # opens the handle, which must not travel to a DataLoader worker
    clone = pickle.loads(pickle.dumps(dataset))
    np.testing.assert_array_equal(clone[2].rgb, rgb[2])


def test_nyu_bad_files_are_named(tmp_path):
    rgb, depth = nyu_frames(2, 12, 16)
    path = tmp_path / "labeled.mat"
    with h5py.File(path, "w") as mat:  # H x W x 3 order, i.e. not what MATLAB writes
        mat.create_dataset("images", data=rgb)
        mat.create_dataset("depths", data=depth.transpose(0, 2, 1))
    with pytest.raises(InputError, match=r"labeled\.mat.*'images'.*\(N, 3, W, H\)"):
        NyuV2Dataset(path, split="all")
    with h5py.File(path, "w") as mat:
        mat.create_dataset("images", data=rgb.transpose(0, 3, 2, 1))
    with pytest.raises(InputError, match="missing dataset 'depths'"):
        NyuV2Dataset(path, split="all")
    with h5py.File(path, "w") as mat:
        mat.create_dataset("images", data=rgb.transpose(0, 3, 2, 1))
        mat.create_dataset("depths", data=depth)  # (N, H, W): axes not reversed
    with pytest.raises(InputError, match="'depths' must be float of shape"):
        NyuV2Dataset(path, split="all")
    with pytest.raises(InputError, match="not found"):
        NyuV2Dataset(tmp_path / "absent.mat", split="all")
    (tmp_path / "text.mat").write_text("not hdf5")
    with pytest.raises(InputError, match="MATLAB v7.3"):
        NyuV2Dataset(tmp_path / "text.mat", split="all")


def test_nyu_split_indices_are_one_based(tmp_path):
    rgb, depth = nyu_frames(3, 12, 16)
    write_nyu_mat(tmp_path / "labeled.mat", rgb, depth)
    scipy.io.savemat(tmp_path / "splits.mat", {"trainNdxs": np.array([[0.0], [1.0]]), "testNdxs": np.array([[2.0]])})
    with pytest.raises(InputError, match="1-based"):
        NyuV2Dataset(tmp_path / "labeled.mat", split="train")
    scipy.io.savemat(tmp_path / "splits.mat", {"trainNdxs": np.array([[1.0], [4.0]]), "testNdxs": np.array([[2.0]])})
    with pytest.raises(InputError, match=r"1\.\.3"):
        NyuV2Dataset(tmp_path / "labeled.mat", split="train")
    assert len(NyuV2Dataset(tmp_path / "labeled.mat", split="test")) == 1
    with pytest.raises(InputError, match="splits.mat"):
        NyuV2Dataset(tmp_path / "labeled.mat", split="test", splits_path=tmp_path / "nope.mat")


def test_nyu_sparse_points_are_seeded_per_frame(tmp_path):
    rgb, depth = nyu_frames(3, 24, 32)
    depth[1, :, :10] = 0.0  # holes in the ground truth never receive points
    write_nyu_mat(tmp_path / "labeled.mat", rgb, depth)
    dataset = NyuV2Dataset(tmp_path / "labeled.mat", split="all", sparse=UniformRandom(20), seed=3)
    sample = dataset[1]
    assert sample.sparse_valid.sum() == 20 and sample.sparse_requested == 20 and sample.sparse_shortfall == 0
    assert not sample.sparse_valid[:, :10].any()
    np.testing.assert_array_equal(sample.sparse_depth_m[sample.sparse_valid], depth[1][sample.sparse_valid])
    assert np.all(sample.sparse_depth_m[~sample.sparse_valid] == 0)
    again = NyuV2Dataset(tmp_path / "labeled.mat", split="all", sparse=UniformRandom(20), seed=3)[1]
    np.testing.assert_array_equal(again.sparse_valid, sample.sparse_valid)
    other_seed = NyuV2Dataset(tmp_path / "labeled.mat", split="all", sparse=UniformRandom(20), seed=4)[1]
    assert not np.array_equal(other_seed.sparse_valid, sample.sparse_valid)
    assert not np.array_equal(dataset[2].sparse_valid, sample.sparse_valid)


# ---------------------------------------------------------------------------------------------------- TartanAir


def write_tartanair_sequence(folder: Path, n: int, rng: np.random.Generator, h: int = 30, w: int = 40) -> dict:
    frames = []
    for i in range(n):
        rgb = random_rgb(rng, h, w)
        depth = rng.uniform(0.3, 900.0, size=(h, w)).astype(np.float32)  # sky is far in TartanAir
        write_rgb(folder / "image_left" / f"{i:06d}_left.png", rgb)
        (folder / "depth_left").mkdir(parents=True, exist_ok=True)
        np.save(folder / "depth_left" / f"{i:06d}_left_depth.npy", depth)
        frames.append((rgb, depth))
    poses = np.hstack([rng.normal(size=(n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))])
    np.savetxt(folder / "pose_left.txt", poses)
    return dict(frames=frames, poses=poses)


def test_tartanair_enumerates_and_round_trips(tmp_path):
    rng = np.random.default_rng(RNG_SEED)
    written = {
        "abandonedfactory/Easy/P000": write_tartanair_sequence(tmp_path / "abandonedfactory/Easy/P000", 3, rng),
        "abandonedfactory/Hard/P001": write_tartanair_sequence(tmp_path / "abandonedfactory/Hard/P001", 2, rng),
        # downloads often nest the environment twice
        "office/office/Easy/P000": write_tartanair_sequence(tmp_path / "office/office/Easy/P000", 1, rng),
    }
    names = [s.name for s in find_sequences(tmp_path)]
    assert names == sorted(written)
    dataset = TartanAirDataset(tmp_path)
    assert len(dataset) == 6
    index = 0
    for name in sorted(written):
        for i, (rgb, depth) in enumerate(written[name]["frames"]):
            sample = dataset[index]
            assert sample.name == f"{name}/{i:06d}"
            np.testing.assert_array_equal(sample.rgb, rgb)
            np.testing.assert_array_equal(sample.depth_gt_m, depth)
            np.testing.assert_array_equal(sample.K, [[320, 0, 320], [0, 320, 240], [0, 0, 1]])
            np.testing.assert_allclose(dataset.pose_ned(index), written[name]["poses"][i], rtol=0, atol=1e-12)
            assert sample.pose is None
            index += 1
    picked = TartanAirDataset(tmp_path, sequences=["abandonedfactory/Hard/P001"])
    assert len(picked) == 2
    np.testing.assert_array_equal(picked[1].rgb, written["abandonedfactory/Hard/P001"]["frames"][1][0])
    with pytest.raises(InputError, match="no sequence 'abandonedfactory/Easy/P009'"):
        TartanAirDataset(tmp_path, sequences=["abandonedfactory/Easy/P009"])
    np.testing.assert_array_equal(TARTANAIR_K, [[320, 0, 320], [0, 320, 240], [0, 0, 1]])


def test_tartanair_bad_sequences_are_named(tmp_path):
    rng = np.random.default_rng(RNG_SEED)
    folder = tmp_path / "env/Easy/P000"
    write_tartanair_sequence(folder, 2, rng)
    np.savetxt(folder / "pose_left.txt", np.zeros((3, 7)))
    with pytest.raises(InputError, match=r"pose_left\.txt: 3 pose rows for 2 images"):
        TartanAirDataset(tmp_path)
    np.savetxt(folder / "pose_left.txt", np.zeros((2, 6)))
    with pytest.raises(InputError, match="7 columns"):
        TartanAirDataset(tmp_path)
    np.savetxt(folder / "pose_left.txt", np.zeros((2, 7)))
    np.save(folder / "depth_left" / "000001_left_depth.npy", np.ones((30, 41), np.float32))
    dataset = TartanAirDataset(tmp_path)
    with pytest.raises(InputError, match=r"000001_left_depth\.npy: expected float metres of shape \(30, 40\)"):
        dataset[1]
    (folder / "depth_left" / "000001_left_depth.npy").unlink()
    with pytest.raises(InputError, match="no depth for 1 images"):
        TartanAirDataset(tmp_path)
    with pytest.raises(InputError, match="no TartanAir sequences"):
        TartanAirDataset(tmp_path / "env" / "Easy" / "P000" / "depth_left")


def test_nan_ground_truth_is_refused(tmp_path):
    rng = np.random.default_rng(RNG_SEED)
    folder = tmp_path / "env/Easy/P000"
    write_tartanair_sequence(folder, 1, rng)
    depth = np.ones((30, 40), np.float32)
    depth[3, 4] = np.nan
    np.save(folder / "depth_left" / "000000_left_depth.npy", depth)
    with pytest.raises(InputError, match="1 NaN/inf"):
        TartanAirDataset(tmp_path)[0]


def test_depth_sample_validates_shapes():
    rgb = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(InputError, match="float32 of shape"):
        DepthSample("x", rgb, np.zeros((4, 6), np.float32), np.eye(3))
    with pytest.raises(InputError, match="together"):
        DepthSample("x", rgb, np.zeros((4, 5), np.float32), np.eye(3), sparse_depth_m=np.zeros((4, 5), np.float32))


# ---------------------------------------------------------------------------------------------------- sparse


def test_uniform_points_exact_count_on_valid_depth():
    rng = np.random.default_rng(RNG_SEED)
    depth = quantised_depth(rng, 40, 50, invalid_fraction=0.5)
    points = UniformRandom(300).sample(None, depth, stream(1, "test"))
    assert points.count == 300 and points.shortfall == 0 and points.valid.sum() == 300
    assert np.all(depth[points.valid] > 0)
    np.testing.assert_array_equal(points.depth_m[points.valid], depth[points.valid])
    assert np.all(points.depth_m[~points.valid] == 0)
    np.testing.assert_array_equal(points.valid[points.rows, points.cols], True)
    same = UniformRandom(300).sample(None, depth, stream(1, "test"))
    np.testing.assert_array_equal(same.valid, points.valid)
    assert not np.array_equal(UniformRandom(300).sample(None, depth, stream(2, "test")).valid, points.valid)


@pytest.mark.parametrize("protocol", [UniformRandom(10), HarrisKMeans(10, n_candidates=20)])
def test_shortfall_is_reported_not_padded(protocol):
    depth = np.zeros((20, 30), np.float32)
    spots = [(1, 2), (5, 5), (10, 20), (19, 29), (0, 0), (7, 13)]
    for r, c in spots:
        depth[r, c] = 1.5
    rgb = random_rgb(np.random.default_rng(0), 20, 30)
    points = protocol.sample(rgb, depth, stream(0, "shortfall"))
    assert points.requested == 10 and points.count == 6 and points.shortfall == 4
    assert sorted(zip(points.rows.tolist(), points.cols.tolist())) == sorted(spots)


def textured_half_image(h: int, w: int) -> np.ndarray:
    """Left half flat grey, right half an 8-px checkerboard: Harris corners only on the right."""
    y, x = np.mgrid[0:h, 0:w]
    board = (((y // 8) + (x // 8)) % 2 * 200 + 25).astype(np.uint8)
    grey = np.where(x >= w // 2, board, 128).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def test_harris_kmeans_points_follow_texture():
    h, w = 96, 128
    rgb = textured_half_image(h, w)
    depth = np.full((h, w), 2.0, np.float32)
    depth[60:, :] = 0.0  # lower band without depth, corners there must not be used
    protocol = HarrisKMeans(n_points=40, n_candidates=600)
    points = protocol.sample(rgb, depth, stream(5, "harris"))
    assert points.count == 40 and len(set(zip(points.rows.tolist(), points.cols.tolist()))) == 40
    assert np.all(points.cols >= w // 2 - 3)  # the flat half has no corner response
    assert np.all(points.rows < 60) and np.all(depth[points.valid] > 0)
    np.testing.assert_array_equal(points.depth_m[points.valid], 2.0)
    again = protocol.sample(rgb, depth, stream(5, "harris"))
    np.testing.assert_array_equal(again.valid, points.valid)


def test_harris_candidate_orders():
    rgb = textured_half_image(64, 64)
    valid = np.ones((64, 64), bool)
    strongest = HarrisKMeans(n_points=10, n_candidates=50)
    response = strongest.harris_response(rgb).ravel()
    assert np.all(response[strongest.candidates(rgb, valid)] > 0)  # corners
    # KBNet's script sorts ascending: the most negative responses, i.e. edges.
    kbnet = HarrisKMeans(n_points=10, n_candidates=50, candidate_order="kbnet")
    chosen = kbnet.candidates(rgb, valid)
    assert np.all(response[chosen] < 0)
    assert response[chosen].max() <= np.sort(response)[49]


def test_harris_kmeans_real_size_exact_count():
    rng = np.random.default_rng(RNG_SEED)
    rgb = cv2.GaussianBlur(random_rgb(rng, 480, 640), (5, 5), 0)
    depth = quantised_depth(rng, 480, 640, invalid_fraction=0.3)
    points = HarrisKMeans(1500).sample(rgb, depth, stream(0, "nyu", "1"))
    assert points.count == 1500 and points.valid.sum() == 1500 and np.all(depth[points.valid] > 0)


def test_snapping_gives_distinct_nearest_pixels():
    pixels = np.stack(np.mgrid[0:3, 0:3].reshape(2, -1), axis=1).astype(float)
    chosen = _snap_to_distinct(np.zeros((5, 2)), pixels)
    assert len(set(chosen.tolist())) == 5
    assert tuple(pixels[chosen[0]]) == (0.0, 0.0)
    distances = np.linalg.norm(pixels[chosen], axis=1)
    np.testing.assert_allclose(np.sort(distances), np.sort(np.linalg.norm(pixels, axis=1))[:5])


def test_parse_sparse_protocol():
    assert parse_sparse_protocol("uniform:500") == UniformRandom(500)
    assert parse_sparse_protocol("harris_kmeans") == HarrisKMeans(1500)
    with pytest.raises(InputError, match="choices: uniform"):
        parse_sparse_protocol("corners:10")
    with pytest.raises(InputError, match="integer"):
        parse_sparse_protocol("uniform:many")
    with pytest.raises(InputError, match="positive integer"):
        UniformRandom(0)


def test_nyu_k_matches_reference():
    assert NYU_K[0, 0] == pytest.approx(518.8579, abs=1e-4) and NYU_K[1, 2] == pytest.approx(253.7362, abs=1e-4)
