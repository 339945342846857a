"""Exports read the way their real clients read them: kalibr_bagcreater's name parsing and string sort, a
rosbags reader, KBNet's setup_dataset_void.py (string-sorted globs, read_paths, load_validity_map's {0, 256}
assertion, train/test lists), and cv2.FileStorage as OpenVINS opens its Kalibr files.

The sequence is 12 frames at 1 Hz, so its clock crosses 10 s: variable-width names would misorder there."""

import glob
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from helpers import generated, run_cli, run_in_process
from PIL import Image

from visynth.base.errors import InputError
from visynth.imu_synth.formats import read_euroc_imu_csv
from visynth.imu_synth.params import read_imu_yaml
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import load_config
from visynth.sim.dataset.manifest import load_manifest
from visynth.sim.export import export
from visynth.sim.formats.stamps import EPOCH_OFFSET_NS, euroc_name, void_name
from visynth.sim.formats.void import write_depth_png, write_validity_png
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse
from visynth.sim.sparse.void_export import read_note

BLANKED = 4  # a frame whose sparse set is emptied, as a tracker with nothing to track leaves it
TWO_POINTS = 6  # a frame left with 2 points in VI-Depth's range: listed before, and VI-Depth asserted on it
THREE_POINTS = 8  # 3 points in range (and one at 6 m): exactly VI-Depth's minimum, so listed


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("clients") / "room"
    generated(d, frames=12, fps=1.0, width=48, height=36, seed=3, imu="euroc", imu_rate=20.0, sparse=("uniform:20:gt",))
    sparse_dir = d / "sparse" / "uniform_20_gt"
    write_depth_png(sparse_dir / "depth" / f"{BLANKED:06d}.png", np.zeros((36, 48)))
    write_validity_png(sparse_dir / "validity" / f"{BLANKED:06d}.png", np.zeros((36, 48), bool))
    for frame, depths in ((TWO_POINTS, (1.0, 2.0)), (THREE_POINTS, (0.5, 1.5, 4.9, 6.0))):
        depth, valid = np.zeros((36, 48)), np.zeros((36, 48), bool)
        for k, z in enumerate(depths):
            depth[5 + 3 * k, 7 + 5 * k], valid[5 + 3 * k, 7 + 5 * k] = z, True
        write_depth_png(sparse_dir / "depth" / f"{frame:06d}.png", depth)
        write_validity_png(sparse_dir / "validity" / f"{frame:06d}.png", valid)
    return d


def kalibr_stamp(name: str) -> int:
    """kalibr_bagcreater: Time(sec=int(name[0:-9]), nanosec=int(name[-9:])) — raises on < 10 digits."""
    return int(name[0:-9]) * 1_000_000_000 + int(name[-9:])


def test_stamp_names_have_one_width_and_sort_as_time():
    t = np.arange(25) * 0.5  # crosses 10 s
    ns = np.rint(t * 1e9).astype(np.int64) + EPOCH_OFFSET_NS
    for name in (euroc_name, void_name):
        names = [name(n) for n in ns]
        assert len({len(s) for s in names}) == 1 and sorted(names) == names
    assert euroc_name(EPOCH_OFFSET_NS) == "1700000000000000000"
    assert void_name(EPOCH_OFFSET_NS + 10_123_450_000) == "1700000010.1235"  # rounded to 4 decimals, VOID's form
    assert euroc_name(1_000_000_000) == "0000000001000000000" and kalibr_stamp("0000000001000000000") == 10**9


def test_euroc_names_parse_in_kalibr_bagcreater(seq_dir, tmp_path):
    export(seq_dir, "euroc", tmp_path / "e")
    cam = tmp_path / "e" / "mav0" / "cam0"
    rows = [line.split(",") for line in (cam / "data.csv").read_text().splitlines()[1:]]
    # kalibr_bagcreater: os.walk the camera folder, sort (stem, path) pairs as strings
    stems = sorted(os.path.splitext(f)[0] for f in os.listdir(cam / "data"))
    assert [s + ".png" for s in stems] == [r[1] for r in rows]  # string order is time order
    assert [kalibr_stamp(s) for s in stems] == [int(r[0]) for r in rows]
    seq = load_sequence(seq_dir)
    expected = np.rint(seq.times * 1e9).astype(np.int64) + EPOCH_OFFSET_NS
    assert [int(r[0]) for r in rows] == expected.tolist() and seq.times[-1] > 10
    # ... and its IMU rows: createImuMessge(row[0], ...) splits str(row[0]) the same way
    imu_rows = (tmp_path / "e" / "mav0" / "imu0" / "data.csv").read_text().splitlines()[1:]
    imu_ns = [kalibr_stamp(r.split(",")[0]) for r in imu_rows]
    assert min(imu_ns) >= EPOCH_OFFSET_NS and imu_ns == sorted(imu_ns)
    # OpenCV (ORB-SLAM3, OpenVINS) can open the EuRoC sensor yaml
    fs = cv2.FileStorage(str(cam / "sensor.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("rate_hz").real() == 1.0 and fs.getNode("T_BS").getNode("data").size() == 16


def test_euroc_stamp_column_names_the_files_at_any_offset(seq_dir, tmp_path):
    """A loader that builds data/<stamp>.png from cam0/data.csv's first column (as ORB-SLAM3's EuRoC example
    and most Python loaders do) finds every image, with the default epoch and with --time-offset-ns 1e9."""
    seq = load_sequence(seq_dir)
    for offset in (EPOCH_OFFSET_NS, 1_000_000_000):
        out = tmp_path / f"e{offset}"
        export(seq_dir, "euroc", out, time_offset_ns=offset)
        cam = out / "mav0" / "cam0"
        rows = [line.split(",") for line in (cam / "data.csv").read_text().splitlines()[1:]]
        assert all((cam / "data" / f"{stamp}.png").is_file() for stamp, _ in rows) and len(rows) == len(seq)
        assert [f"{stamp}.png" for stamp, _ in rows] == [name for _, name in rows]
        assert [int(stamp) for stamp, _ in rows] == (np.rint(seq.times * 1e9).astype(np.int64) + offset).tolist()
        for csv in ("imu0/data.csv", "imu0.csv", "state_groundtruth_estimate0/data.csv"):
            stamps = [r.split(",")[0] for r in (out / "mav0" / csv).read_text().splitlines()[1:]]
            assert {len(x) for x in stamps} == {19} and sorted(stamps) == stamps  # one width: string order = time
    assert rows[0][0] == "0000000001000000000"


def bagcreater_discovery(folder: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """What kalibr_bagcreater --folder FOLDER puts in its bag, by its file discovery (ethz-asl/kalibr,
    aslam_offline_calibration/kalibr/python/kalibr_bagcreater): camera folders are any folder named cam* met
    walking FOLDER, but their images are read from FOLDER/<name> (walked for .bmp/.png/.jpg, sorted by stem as
    strings); IMU files are any file met walking FOLDER whose name starts with "imu" and ends in .csv, topic
    "/" + its stem, one header row skipped. Returns {topic: image stems} and {topic: IMU stamp strings}."""
    images, imu = {}, {}
    cams = [d for _, dirs, _ in os.walk(folder) for d in dirs if d[:3] == "cam"]
    for cam in cams:
        camdir = os.path.join(folder, cam)
        found = [
            os.path.splitext(f)[0]
            for _, _, files in (os.walk(camdir) if os.path.exists(camdir) else [])
            for f in files
            if os.path.splitext(f)[1] in (".bmp", ".png", ".jpg")
        ]
        images.setdefault(f"/{cam}/image_raw", []).extend(sorted(found))
    for path, _, files in os.walk(folder):
        for f in files:
            if f[:3] == "imu" and os.path.splitext(f)[1] == ".csv":
                rows = Path(path, f).read_text().splitlines()[1:]
                imu.setdefault(f"/{os.path.splitext(f)[0]}", []).extend(r.split(",")[0] for r in rows)
    return images, imu


def test_kalibr_bagcreater_finds_images_and_imu_in_the_euroc_export(seq_dir, tmp_path):
    export(seq_dir, "euroc", tmp_path / "e")
    images, imu = bagcreater_discovery(str(tmp_path / "e" / "mav0"))
    seq = load_sequence(seq_dir)
    truth = read_euroc_imu_csv(seq_dir / "imu" / "imu0.csv")
    assert list(images) == ["/cam0/image_raw"] and len(images["/cam0/image_raw"]) == len(seq)
    assert list(imu) == ["/imu0"] and len(imu["/imu0"]) == len(truth.timestamps_ns) > 0  # the topics kalibr.yaml names
    assert [kalibr_stamp(x) for x in imu["/imu0"]] == (truth.timestamps_ns + EPOCH_OFFSET_NS).tolist()
    rows = (tmp_path / "e" / "mav0" / "imu0.csv").read_text().splitlines()[1:]
    gyro = np.array([[float(v) for v in r.split(",")[1:4]] for r in rows])  # row[1:4] omega, row[4:7] alpha
    accel = np.array([[float(v) for v in r.split(",")[4:7]] for r in rows])
    assert np.allclose(gyro, truth.gyro) and np.allclose(accel, truth.accel)
    # one level up it finds cam0 but reads DIR/cam0, which does not exist: docs/formats.md says --folder DIR/mav0
    images, _ = bagcreater_discovery(str(tmp_path / "e"))
    assert images == {"/cam0/image_raw": []}


def test_rosbag_first_stamp_is_not_ros_zero(seq_dir, tmp_path):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = export(seq_dir, "rosbag", tmp_path / "b")
    ts = get_typestore(Stores.ROS1_NOETIC)
    with Reader(bag) as r:
        assert r.start_time >= EPOCH_OFFSET_NS
        msgs = [(t, c.topic, ts.deserialize_ros1(raw, c.msgtype)) for c, t, raw in r.messages()]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in msgs]
    assert stamps == [t for t, _, _ in msgs] == sorted(stamps)  # header stamps = bag times, in order
    first_image = next(m for _, topic, m in msgs if topic == "/cam0/image_raw")
    assert (first_image.header.stamp.sec, first_image.header.stamp.nanosec) == (1_700_000_000, 0)


def kbnet_read_paths(path):
    """KBNet data_utils.read_paths: lines until the first empty one."""
    out = []
    with open(path) as f:
        while True:
            p = f.readline().rstrip("\n")
            if p == "":
                break
            out.append(p)
    return out


def kbnet_load_validity_map(path):
    v = np.array(Image.open(path), dtype=np.float32)
    assert np.all(np.unique(v) == [0, 256])  # KBNet's own assertion
    return v


def kbnet_setup(release_dir: str):
    """The checks and the split logic of KBNet's setup_dataset_void.py, run from the folder above data/."""
    train = {
        k: kbnet_read_paths(os.path.join(release_dir, f"train_{k}.txt"))
        for k in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")
    }
    test = {
        k: kbnet_read_paths(os.path.join(release_dir, f"test_{k}.txt"))
        for k in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")
    }
    for lists in (train, test):
        assert len({len(v) for v in lists.values()}) == 1
    placed = {"train": [], "test": [], "unused": []}
    for seq_dirpath in glob.glob(os.path.join(release_dir, "data", "*")):
        image_paths = sorted(glob.glob(os.path.join(seq_dirpath, "image", "*.png")))
        sparse_paths = sorted(glob.glob(os.path.join(seq_dirpath, "sparse_depth", "*.png")))
        validity_paths = sorted(glob.glob(os.path.join(seq_dirpath, "validity_map", "*.png")))
        truth_paths = sorted(glob.glob(os.path.join(seq_dirpath, "ground_truth", "*.png")))
        assert len(image_paths) == len(sparse_paths) == len(validity_paths) == len(truth_paths)
        np.loadtxt(os.path.join(seq_dirpath, "K.txt"))
        for i, image_path in enumerate(image_paths):
            names = {os.path.basename(p[i]) for p in (image_paths, sparse_paths, validity_paths, truth_paths)}
            assert len(names) == 1
            refpath = os.path.join(*image_path.split(os.sep)[2:])
            split = "train" if refpath in train["image"] else "test" if refpath in test["image"] else "unused"
            placed[split].append(image_path)
    for lists in (train, test):
        for path in lists["validity_map"]:
            kbnet_load_validity_map(os.path.join("data", "void_release", path))
    return train, test, placed


def videpth_points(sparse_m: np.ndarray, valid: np.ndarray, min_depth=0.2, max_depth=5.0) -> int:
    """VI-Depth pipeline.py: points with min_depth < d < max_depth that the validity map marks."""
    return int(np.sum((sparse_m < max_depth) * (sparse_m > min_depth) * valid.astype(bool)))


def videpth_check(sparse_path: str, listed_path: str) -> None:
    """VI-Depth's VOID evaluation on one listed frame: the depth PNG / 256 and the validity map, then its
    ``assert np.sum(valid) >= 3`` (without it, its scale-map interpolator raises QhullError QH6214)."""
    sparse = np.array(Image.open(sparse_path), dtype=np.float32) / 256.0
    validity = np.array(Image.open(sparse_path.replace("sparse_depth", "validity_map")), dtype=np.float32) / 256.0
    assert videpth_points(sparse, validity) >= 3, listed_path


def test_void_export_as_kbnet_sets_it_up(seq_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    r = run_in_process(  # test_export_refuses_bad_stamps_and_splits runs the command in a real process
        capsys,
        "export",
        seq_dir,
        "--format",
        "void",
        "--sparse",
        "uniform_20_gt",
        "--out",
        tmp_path / "data" / "void_release",
    )
    assert r.returncode == 0, r.stderr
    train, test, placed = kbnet_setup(os.path.join("data", "void_release", "void_20"))
    seq = load_sequence(seq_dir)
    empty = [i for i in range(len(seq)) if videpth_points(*read_sparse(seq_dir, "uniform_20_gt", i)) < 3]
    assert BLANKED in empty and TWO_POINTS in empty and THREE_POINTS not in empty
    assert (
        f"room: test, {len(seq) - len(empty)} of 12 frames listed ({len(empty)} with fewer than 3 sparse " in r.stdout
    )
    for path in test["sparse_depth"]:  # VI-Depth's evaluation reaches every listed frame
        videpth_check(os.path.join("data", "void_release", path), os.path.join("data", "void_release", path))
    assert train["image"] == [] and len(test["image"]) == len(seq) - len(empty)
    assert len(placed["test"]) == len(test["image"]) and len(placed["unused"]) == len(empty)
    note = read_note(tmp_path / "data" / "void_release" / "void_20")
    entry = note["sequences"]["room"]
    assert entry["split"] == "test" and entry["listed"] == len(test["image"])
    assert len(entry["too_few_points"]) == note["too_few_points_total"] == len(empty)
    assert note["list_rule"] == {"min_points": 3, "min_depth_m": 0.2, "max_depth_m": 5.0}
    # string-sorted files are in time order: their poses are the sequence's poses in order
    poses = sorted(glob.glob(os.path.join("data", "void_release", "void_20", "data", "room", "absolute_pose", "*")))
    assert np.allclose([np.loadtxt(p) for p in poses], seq.poses, atol=1e-8)
    # re-exported as training data (on another clock), the sequence moves from test_* to train_*, and its
    # folder is replaced whole: no frame of the first export is left for the globs
    export(
        seq_dir,
        "void",
        tmp_path / "data" / "void_release",
        sparse="uniform_20_gt",
        split="train",
        time_offset_ns=5 * 10**9,
    )
    train, test, placed = kbnet_setup(os.path.join("data", "void_release", "void_20"))
    assert len(train["image"]) == len(seq) - len(empty) and test["image"] == []
    assert sum(map(len, placed.values())) == len(seq) and os.path.basename(placed["train"][0]) == "0000000005.0000.png"


def test_void_export_of_a_dataset_build_follows_its_splits(tmp_path, monkeypatch):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "seed": 5,
                "frames": 3,
                "fps": 10.0,
                "width": 32,
                "height": 24,
                "quality": "fast",
                "attempts": 1,
                "splits": {"train": 0.34, "val": 0.33, "test": 0.33},
                "families": [
                    {"family": "indoor", "scenes": 3, "trajectories": ["handheld"], "sparse": ["uniform:10:gt"]}
                ],
            }
        )
    )
    build(load_config(cfg), tmp_path / "ds", workers=1, progress=False)
    monkeypatch.chdir(tmp_path)
    release = export(tmp_path / "ds", "void", Path("data") / "void_release", sparse="uniform_10_gt")
    assert release == Path("data") / "void_release" / "void_10"
    records = load_manifest(tmp_path / "ds").sequences
    train, test, placed = kbnet_setup(str(release))
    for split, listed in (("train", train["image"]), ("test", test["image"])):
        want = {f"{r.scene}_{r.sequence}" for r in records if r.split == split}
        assert {p.split("/")[2] for p in listed} == want and len(listed) == 3 * len(want)
    val = kbnet_read_paths(release / "val_image.txt")
    assert {p.split("/")[2] for p in val} == {f"{r.scene}_{r.sequence}" for r in records if r.split == "val"}
    for fmt, split, words in (("euroc", None, "is a dataset build"), ("void", "train", "keeps its build split")):
        with pytest.raises(InputError, match=words):
            export(tmp_path / "ds", fmt, tmp_path / "refused", sparse="uniform_10_gt", split=split)
    assert not (tmp_path / "refused").exists()
    # a single sequence of the build keeps its build split too
    r = next(r for r in records if r.split == "val")
    one = export(r.path(tmp_path / "ds"), "void", tmp_path / "one", sparse="uniform_10_gt")
    assert len(kbnet_read_paths(one / "val_image.txt")) == 3 and kbnet_read_paths(one / "test_image.txt") == []


def test_openvins_reads_the_chain_files_with_filestorage(seq_dir, tmp_path):
    export(seq_dir, "openvins", tmp_path / "o")
    seq = load_sequence(seq_dir)
    imu = seq.meta["imu"]
    params = yaml.safe_load((seq_dir / "imu" / "imu0.yaml").read_text())
    for name in ("kalibr_imucam_chain.yaml", "kalibr_imu_chain.yaml"):
        assert (tmp_path / "o" / name).read_text().startswith("%YAML:1.0\n")
    # OpenVINS: parse_external(..., "cam0", "T_imu_cam", Matrix4d) reads node[r][c]; vectors with >>
    fs = cv2.FileStorage(str(tmp_path / "o" / "kalibr_imucam_chain.yaml"), cv2.FILE_STORAGE_READ)
    cam = fs.getNode("cam0")
    T = np.array([[cam.getNode("T_imu_cam").at(r).at(c).real() for c in range(4)] for r in range(4)])
    assert np.allclose(T @ np.asarray(imu["T_cam_imu"]), np.eye(4), atol=1e-12)
    c = seq.camera
    assert [cam.getNode("intrinsics").at(i).real() for i in range(4)] == [c.fx, c.fy, c.cx, c.cy]
    res = cam.getNode("resolution")
    assert res.at(0).isInt() and [int(res.at(i).real()) for i in range(2)] == [c.width, c.height]
    assert cam.getNode("distortion_model").string() == "radtan" and cam.getNode("distortion_coeffs").size() == 4
    assert cam.getNode("timeshift_cam_imu").real() == imu["timeshift_cam_imu"]
    fs = cv2.FileStorage(str(tmp_path / "o" / "kalibr_imu_chain.yaml"), cv2.FILE_STORAGE_READ)
    imu0 = fs.getNode("imu0")
    for key in (
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "accelerometer_noise_density",
        "accelerometer_random_walk",
    ):
        assert imu0.getNode(key).real() == pytest.approx(params[key], rel=1e-12)
    for key, want in (
        ("Tw", np.eye(3)),
        ("Ta", np.eye(3)),
        ("R_IMUtoACC", np.eye(3)),
        ("R_IMUtoGYRO", np.eye(3)),
        ("Tg", np.zeros((3, 3))),
    ):
        node = imu0.getNode(key)
        assert np.array_equal([[node.at(r).at(k).real() for k in range(3)] for r in range(3)], want)
    assert imu0.getNode("update_rate").real() == 20.0 and imu0.getNode("rostopic").string() == "/imu0"
    # and visynth's own Kalibr reader takes the OpenVINS form back
    assert read_imu_yaml(tmp_path / "o" / "kalibr_imu_chain.yaml").gyroscope_noise_density == pytest.approx(
        params["gyroscope_noise_density"]
    )


def test_export_refuses_bad_stamps_and_splits(seq_dir, tmp_path, capsys):
    cases = (
        (["--format", "euroc", "--time-offset-ns", "0"], "--time-offset-ns 0"),
        (["--format", "rosbag", "--time-offset-ns", "999999999"], ">= 1000000000 ns"),
        (["--format", "euroc", "--split", "train"], "--split is for --format void"),
        (["--format", "void", "--sparse", "uniform_20_gt", "--split", "../x"], "--split '../x'"),
    )
    for i, (args, words) in enumerate(cases):
        out = tmp_path / f"out{len(words)}"
        argv = ("export", seq_dir, *args, "--out", out)
        r = run_cli(*argv) if i == 0 else run_in_process(capsys, *argv)  # one real process, the rest in this one
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not out.exists()
